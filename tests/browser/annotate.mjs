// Drives the browser annotator as a person would: open the page with the token, press the
// keyboard shortcuts, click Undo, and watch a second tab refresh itself over SSE.
// Usage: node annotate.mjs BASE_URL TOKEN SESSION SCREENSHOT.png
// Prints one JSON line with what the pages showed; tests/browser.rs checks it and the log.
import { launch } from "./launch.mjs";

const [base, token, session, shot] = process.argv.slice(2);
const { context, page, errors } = await launch();
const seen = { progress: [], errors };
const progress = async (p) => (await p.locator("#progress").textContent()).trim();
const waitFor = async (p, text) => {
  await p.waitForFunction(
    (t) => document.querySelector("#progress")?.textContent.trim() === t, text, { timeout: 30000 });
  seen.progress.push(await progress(p));
};

await page.goto(`${base}/s/${session}?token=${token}`);
await waitFor(page, "0 / 10 answered");
seen.url_after_token = new URL(page.url()).search; // the token must not stay in the address bar
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
const stepLabel = async () => (await page.locator("#step-label").textContent()).trim();
// It opens where the agent stopped, with what is in view there in words.
seen.opened_on = await stepLabel();
seen.seen_final = (await page.locator("ol.seen li.current").textContent()).trim();
await page.keyboard.press("Home");
seen.after_home = await stepLabel();
seen.seen_first = (await page.locator("ol.seen li.current").textContent()).trim();
await page.keyboard.press("ArrowRight");
seen.step_label = await stepLabel();
await page.keyboard.press("End");
seen.after_end = await stepLabel();
// No ground truth while labelling (the session was made without --show-truth).
seen.truth_before = (await page.locator("dl.stats dd").nth(2).textContent()).trim();
// Who is labelling: a key before a name asks for it; the name is kept in a cookie.
await page.keyboard.press("f");
seen.asked_name = (await page.locator("#msg").textContent()).trim();
await page.fill("#annotator", "ann-1");
await page.press("#annotator", "Enter");
await page.keyboard.press("f");
await waitFor(page, "1 / 10 answered");
seen.truth_after = (await page.locator("dl.stats dd").nth(2).textContent()).trim();
seen.truth_series = await page.locator(".s-gt, .s-base").count();
seen.name_kept = await page.locator("#annotator").inputValue();
await page.keyboard.press("s");
await waitFor(page, "2 / 10 answered");
await page.click("#undo");
await waitFor(page, "1 / 10 answered");

// A second tab on the same session: it refreshes when the first one answers.
const other = await context.newPage();
await other.goto(`${base}/s/${session}`);
await waitFor(other, "1 / 10 answered");
await page.keyboard.press("k");
await waitFor(page, "2 / 10 answered");
await waitFor(other, "2 / 10 answered");
seen.other_tab = await progress(other);
seen.other_name = await other.locator("#annotator").inputValue();
// Change the first answer from the history page: one logged event.
await page.goto(`${base}/s/${session}/history`);
await page.click('button.relabel[data-target="1"][data-feedback="success"]');
await page.waitForFunction(() => document.querySelector("#msg")?.textContent.includes("changed"), null, { timeout: 30000 });
seen.relabelled = (await page.locator("#msg").textContent()).trim();
await page.goto(`${base}/s/${session}`);
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
await page.screenshot({ path: shot, fullPage: true });
await context.close();
console.log(JSON.stringify(seen));
