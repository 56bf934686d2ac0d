// Answers "unsure" with a reason and a comment in the session page, as a person would, then
// fetches the export the way the summary's link does, and reads the history page. Usage: node unsure.mjs BASE_URL TOKEN
// SESSION. Prints one JSON line; tests/browser.rs checks it.
import { launch } from "./launch.mjs";

const [base, token, session] = process.argv.slice(2);
const { context, page, errors } = await launch();
const seen = { errors };
await page.goto(`${base}/s/${session}?token=${token}`);
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
await page.fill("#annotator", "ann");
await page.press("#annotator", "Enter");
seen.episode = await page.locator("#annotate").getAttribute("data-episode");
seen.instruction = (await page.locator("h1.instruction").textContent()).trim();
await page.selectOption("#reason", "broken_episode");
await page.fill("#comment", "the door, is \"missing\"");
await page.click("#unsure");
await page.waitForFunction(
  () => document.querySelector("#progress")?.textContent.trim().startsWith("1 /"), null, { timeout: 30000 });
seen.said = (await page.locator("#msg").textContent()).trim();
const get = (format) => page.evaluate(async ([s, f]) => {
  const r = await fetch(`/api/sessions/${encodeURIComponent(s)}/export?format=${f}`);
  return r.text();
}, [session, format]);
seen.csv = await get("csv");
seen.jsonl = await get("jsonl");
// The history page lists each answer with its instruction, and opens it to watch again.
await page.goto(`${base}/s/${session}/history`);
seen.history = await page.locator("td.instruction").allTextContents();
seen.watch = await page.locator("a", { hasText: "watch again" }).count();
console.log(JSON.stringify(seen));
await context.close();
