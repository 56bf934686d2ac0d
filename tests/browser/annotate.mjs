// Drives the browser annotator as a person would: open the page with the token, press the
// keyboard shortcuts, click Undo, and watch a second tab refresh itself over SSE.
// Usage: node annotate.mjs BASE_URL TOKEN SESSION SCREENSHOT.png
// Prints one JSON line with what the pages showed; tests/browser.rs checks it and the log.
import { chromium } from "playwright-core";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

const [base, token, session, shot] = process.argv.slice(2);
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
const profile = mkdtempSync(join(tmpdir(), "feedtta-chromium-"));
// The machine has no outside network: keep chromium from trying to reach it.
const context = await chromium.launchPersistentContext(profile, {
  executablePath,
  headless: true,
  viewport: { width: 1500, height: 1000 },
  args: [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const seen = { progress: [], errors: [] };
const page = context.pages()[0] || (await context.newPage());
page.on("pageerror", (e) => seen.errors.push(String(e)));
page.on("console", (m) => { if (m.type() === "error") seen.errors.push(m.text()); });
page.on("response", (r) => { if (r.status() >= 400) seen.errors.push(`${r.status()} ${r.url()}`); });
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
