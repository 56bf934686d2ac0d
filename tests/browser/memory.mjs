// Opens a session page whose pending episode memory shaped, as a person would, and reports
// what the page says about it. Usage: node memory.mjs BASE_URL TOKEN SESSION
// Prints one JSON line; tests/browser.rs checks it.
import { launch } from "./launch.mjs";

const [base, token, session] = process.argv.slice(2);
const { context, page, errors } = await launch();
const seen = { errors };
await page.goto(`${base}/s/${session}?token=${token}`);
await page.waitForSelector("ul.memory li", { timeout: 30000 });
seen.memory = await page.locator("ul.memory li").allTextContents();
seen.visible = await page.locator("ul.memory").isVisible();
console.log(JSON.stringify(seen));
await context.close();
