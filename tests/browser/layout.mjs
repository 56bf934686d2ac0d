// Steps through a session page's pending episode as a person would and measures, at each
// step, the boxes the browser drew for the map's markers and names (frontier circles, their
// scores, STOP, start/end/goal marks, room names): two that overlap are reported. Also the
// chart legends' size against the body's, the maps' level names, and whether a step line
// shows raw numbers. Each episode is seen with its goal revealed (g). Usage: node layout.mjs BASE_URL TOKEN SESSION [SCREENSHOT.png]
// Prints one JSON line; tests/browser.rs checks it.
import { launch } from "./launch.mjs";

const [base, token, session, episodes, shot] = process.argv.slice(2);
const { context, page, errors } = await launch();
await page.goto(`${base}/s/${session}?token=${token}`);
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
await page.fill("#annotator", "layout");
await page.press("#annotator", "Enter");
const seen = { errors, episodes: 0, steps: 0, boxes: 0, frontier_steps: 0, overlaps: [], step_lines: [], levels: [] };
for (let e = 0; e < Number(episodes); e++) {
// The goal shown: the expert's path and the goal's mark are drawn (and checked) too.
await page.keyboard.press("g");
await page.waitForURL(/reveal=1/);
await page.waitForFunction(() => document.querySelector("#pano")?.complete);
const last = Number(await page.locator("#annotate").getAttribute("data-last-step"));
seen.steps += last + 1;
seen.episodes += 1;
await page.keyboard.press("Home");
for (let t = 0; t <= last; t++) {
  const found = await page.evaluate((t) => {
    const sel = "svg.map .frontier.current circle.frontier-node, svg.map .frontier.current text, " +
      "svg.map > text.mark, svg.map > text.room-label";
    const items = [...document.querySelectorAll(sel)]
      .map((el) => ({ el, r: el.getBoundingClientRect() }))
      .filter(({ r }) => r.width > 0 && r.height > 0)
      .map(({ el, r }) => ({
        what: (el.tagName === "circle" ? "circle " + el.querySelector("title")?.textContent : el.textContent),
        svg: [...document.querySelectorAll("svg.map")].indexOf(el.closest("svg")),
        r: [r.left, r.top, r.right, r.bottom],
      }));
    const overlaps = [];
    for (let i = 0; i < items.length; i++) {
      for (let j = i + 1; j < items.length; j++) {
        const [a, b] = [items[i].r, items[j].r];
        if (items[i].svg === items[j].svg && a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]) {
          overlaps.push(`${document.querySelector("#annotate").dataset.episode} step ${t + 1}: "${items[i].what}" and "${items[j].what}"`);
        }
      }
    }
    const line = document.querySelector("ol.steps li.current")?.textContent ?? "";
    const frontier = document.querySelectorAll("svg.map .frontier.current circle.frontier-node").length;
    return { boxes: items.length, overlaps, line, frontier };
  }, t);
  seen.boxes += found.boxes;
  seen.overlaps.push(...found.overlaps);
  seen.step_lines.push(found.line);
  if (found.frontier > 0) seen.frontier_steps += 1;
  if (t < last) await page.keyboard.press("ArrowRight");
}
seen.levels.push(await page.locator("figure.floor figcaption").allTextContents());
if (e + 1 < Number(episodes)) {
  const before = await page.locator("#annotate").getAttribute("data-seq");
  await page.keyboard.press("k");
  await page.waitForFunction((b) => document.querySelector("#annotate")?.dataset.seq !== b, before, { timeout: 30000 });
  await page.waitForFunction(() => document.querySelector("#pano")?.complete);
}
}
const px = (sel) => page.evaluate((s) => {
  const el = document.querySelector(s);
  return el ? parseFloat(getComputedStyle(el).fontSize) * (el.getBoundingClientRect().height > 0 ? 1 : 0) : 0;
}, sel);
seen.body_px = await px("body");
seen.legend_px = await px("figure.chart .legend .key");
seen.legends = await page.locator("figure.chart .legend .key").allTextContents();
if (shot) await page.screenshot({ path: shot, fullPage: true });
await context.close();
console.log(JSON.stringify(seen));
