// Drives a rotorsweep view.html in the system chromium, headless, through the DevTools
// protocol (puppeteer-core), and prints what the page showed as JSON on stdout; the Rust
// test (tests/view.rs) checks it against the scan's files.
//
//   node view_check.mjs PAGE.html SCREENSHOT_DIR '{"hover":[[i,j],...],"click":[i,j],"zoom":[i,j],"outdir":"..."}'
//
// CHROMIUM names the browser (default /usr/bin/chromium).
import puppeteer from "puppeteer-core";
import { mkdirSync } from "node:fs";
import { join, resolve } from "node:path";

const [page_path, shots, plan_json] = process.argv.slice(2);
const plan = JSON.parse(plan_json);
mkdirSync(shots, { recursive: true });
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage"],
});
const out = { hover: [], requests: [] };
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 1440, height: 1000 });
  // The page must not reach for anything but itself.
  page.on("request", r => { if (!r.url().startsWith("file:")) out.requests.push(r.url()); });
  const errors = [];
  page.on("pageerror", e => errors.push(String(e)));
  const t0 = Date.now();
  await page.goto("file://" + resolve(page_path), { waitUntil: "load", timeout: 120000 });
  await page.waitForFunction(() => window.rsView && window.rsView.ready, { timeout: 120000 });
  out.ready_ms = Date.now() - t0;
  // What hostile data could have done: run a script (window.PWNED) or add an element.
  out.injected = await page.evaluate(() => ({
    pwned: window.PWNED === undefined ? null : String(window.PWNED),
    img: document.querySelectorAll("img, iframe, object, embed").length,
    scripts: document.scripts.length,
    title: document.getElementById("title").textContent,
  }));
  out.partial = await page.evaluate(() => document.getElementById("partial")?.textContent ?? null);
  if (plan.outdir !== undefined) {
    await page.$eval("#outdir", (e, v) => { e.value = v; e.dispatchEvent(new Event("input")); }, plan.outdir);
    out.command = await page.$eval("#command", e => e.textContent);
  }
  await page.screenshot({ path: join(shots, "view.png") });
  const at = async ([i, j]) => page.evaluate((i, j) => window.rsView.cellCenter(i, j), i, j);
  for (const cell of plan.hover) {
    const p = await at(cell);
    await page.mouse.move(p.x, p.y);
    out.hover.push(await page.evaluate(() => {
      const r = document.getElementById("readout");
      const rows = {};
      for (const td of r.querySelectorAll("td.v")) rows[td.dataset.k] = td.textContent;
      return { point: Number(r.dataset.point), period: Number(r.dataset.period), rows };
    }));
  }
  if (plan.click) {
    const p = await at(plan.click);
    await page.mouse.click(p.x, p.y);
    out.click = await page.evaluate(() => {
      const el = document.getElementById("panel");
      return { point: Number(el.dataset.point), count: Number(el.dataset.count),
               head: document.getElementById("panel-head").textContent,
               list: document.getElementById("hitlist").textContent };
    });
    await page.screenshot({ path: join(shots, "view-click.png") });
  }
  if (plan.zoom) {
    const p = await at(plan.zoom);
    await page.mouse.move(p.x, p.y);
    for (let k = 0; k < 4; k++) {
      await page.mouse.wheel({ deltaY: -120 });
      await new Promise(r => setTimeout(r, 50));
    }
    out.zoom = await page.evaluate(() => {
      const c = document.getElementById("command");
      const s = window.rsView.state;
      return { command: c.textContent, cells: Number(c.dataset.cells),
               view: [s.x0, s.x1, s.y0, s.y1], draw_ms: window.rsView.lastDrawMs };
    });
    await page.screenshot({ path: join(shots, "view-zoom.png") });
  }
  // The bifurcation markers (--floquet): how many are drawn, then with the toggle off.
  if (await page.$("#bifurcations")) {
    const on = await page.evaluate(() => window.rsView.marks);
    await page.screenshot({ path: join(shots, "view-bifurcations.png") });
    await page.click("#bifurcations");
    out.marks = { on, off: await page.evaluate(() => window.rsView.marks) };
    await page.click("#bifurcations");
  }
  // --continuation both: the hits drawn for each sweep the toggle offers.
  const sweeps = await page.$$("input[name=sweep]");
  if (sweeps.length) {
    out.sweeps = { initial: await page.evaluate(() => window.rsView.drawn || null) };
    for (const r of sweeps) {
      await r.click();
      const name = await page.evaluate(e => e.value, r);
      out.sweeps[name] = await page.evaluate(() => window.rsView.drawn || null);
      await page.screenshot({ path: join(shots, "view-sweep-" + name + ".png") });
    }
  }
  const layers = await page.$$("input[name=layer]");
  for (const l of layers.slice(1)) {
    await l.click();
    const name = await page.evaluate(e => e.value, l);
    await page.screenshot({ path: join(shots, "view-" + name + ".png") });
  }
  out.errors = errors;
} finally {
  await browser.close();
}
console.log(JSON.stringify(out));
