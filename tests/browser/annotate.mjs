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
await page.keyboard.press("f");
await waitFor(page, "1 / 10 answered");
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
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
await page.screenshot({ path: shot, fullPage: true });
await context.close();
console.log(JSON.stringify(seen));
