// Takes docs/browser.png: the annotation page of a session as a person first sees it.
// Usage: node screenshot.mjs URL_WITH_TOKEN OUT.png [WIDTH HEIGHT]
// (serve a copy of a shipped session, e.g. `feedtta serve --sessions /tmp/copy --token T`,
// and pass http://127.0.0.1:8080/s/synth7-feedtta-sgr?token=T).
import { chromium } from "playwright-core";

const [url, out, width = "1400", height = "1000"] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
});
const page = await browser.newPage({ viewport: { width: Number(width), height: Number(height) } });
await page.goto(url);
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
await page.screenshot({ path: out });
await browser.close();
