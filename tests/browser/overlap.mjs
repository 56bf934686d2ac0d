// Two people on one session that asks two per episode (`--overlap 2`), each in their own
// browser (their own cookies): both see the same episode, the first answer waits for the
// second. Usage: node overlap.mjs BASE_URL TOKEN SESSION
// Prints one JSON line; tests/browser.rs checks it and the log.
import { launch } from "./launch.mjs";

const [base, token, session] = process.argv.slice(2);
const a = await launch();
const b = await launch();
const seen = { errors: a.errors.concat(b.errors) };
const episode = async (p) => p.locator("#annotate").getAttribute("data-episode");
const named = async (p, name) => {
  await p.goto(`${base}/s/${session}?token=${token}`);
  await p.waitForFunction(() => document.querySelector("#pano")?.complete);
  await p.fill("#annotator", name);
  await p.press("#annotator", "Enter");
};
await named(a.page, "ann-a");
await named(b.page, "ann-b");
seen.episode_a = await episode(a.page);
seen.episode_b = await episode(b.page);
await a.page.keyboard.press("s");
await a.page.waitForFunction(
  () => document.querySelector("#you")?.textContent.includes("you answered"), null, { timeout: 30000 });
seen.waiting_a = (await a.page.locator("#you").textContent()).trim();
seen.progress_after_a = (await a.page.locator("#progress").textContent()).trim();
await b.page.reload();
await b.page.waitForFunction(() => document.querySelector("#pano")?.complete);
seen.episode_b_after = await episode(b.page);
seen.waiting_b = (await b.page.locator("#you").textContent()).trim();
await b.page.keyboard.press("s");
await b.page.waitForFunction(
  () => document.querySelector("#progress")?.textContent.trim().startsWith("1 /"), null, { timeout: 30000 });
seen.progress_after_b = (await b.page.locator("#progress").textContent()).trim();
await a.context.close();
await b.context.close();
console.log(JSON.stringify(seen));
