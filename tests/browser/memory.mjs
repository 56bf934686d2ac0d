// Opens a session page whose pending episode memory shaped, as a person would, and reports
// what the page says about it. Usage: node memory.mjs BASE_URL TOKEN SESSION
// Prints one JSON line; tests/browser.rs checks it.
import { chromium } from "playwright-core";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

const [base, token, session] = process.argv.slice(2);
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
const profile = mkdtempSync(join(tmpdir(), "feedtta-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath,
  headless: true,
  viewport: { width: 1500, height: 1000 },
  args: [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const seen = { errors: [] };
const page = context.pages()[0] || (await context.newPage());
page.on("pageerror", (e) => seen.errors.push(String(e)));
page.on("response", (r) => { if (r.status() >= 400) seen.errors.push(`${r.status()} ${r.url()}`); });
await page.goto(`${base}/s/${session}?token=${token}`);
await page.waitForSelector("ul.memory li", { timeout: 30000 });
seen.memory = await page.locator("ul.memory li").allTextContents();
seen.visible = await page.locator("ul.memory").isVisible();
console.log(JSON.stringify(seen));
await context.close();
