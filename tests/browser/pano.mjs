// Opens a session page and reads back pixels of its panorama as the page decoded them.
// Usage: node pano.mjs BASE_URL TOKEN SESSION PROBES_JSON  (PROBES_JSON: [[x, y], ...] in
// the picture's own pixels). Prints one JSON line; tests/browser.rs checks it.
import { launch } from "./launch.mjs";

const [base, token, session, probes] = process.argv.slice(2);
const { context, page, errors } = await launch();
await page.goto(`${base}/s/${session}?token=${token}`);
await page.waitForFunction(() => {
  const img = document.querySelector("#pano");
  return img && img.complete && img.naturalWidth > 0;
}, null, { timeout: 30000 });
const seen = await page.evaluate((probes) => {
  const img = document.querySelector("#pano");
  const canvas = document.createElement("canvas");
  canvas.width = img.naturalWidth;
  canvas.height = img.naturalHeight;
  const ctx = canvas.getContext("2d");
  ctx.drawImage(img, 0, 0);
  const pixels = probes.map(([x, y]) => Array.from(ctx.getImageData(x, y, 1, 1).data.slice(0, 3)));
  return { size: [img.naturalWidth, img.naturalHeight], pixels, visible: img.offsetWidth > 0 };
}, JSON.parse(probes));
console.log(JSON.stringify({ errors, ...seen }));
await context.close();
