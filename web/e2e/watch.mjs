#!/usr/bin/env node
// Keep the viewer open in headless Chromium for a while, as a user watching it would
// (bench/bench_demo.py: the browser's load next to the demo), and report what it did:
//
//   node e2e/watch.mjs --url http://127.0.0.1:8080/ --seconds 20 [--screenshot FILE]
//
// The last line of stdout is "RESULT " + JSON: frames received and animation frames per
// second, the renderer, the 3D pane's state (data-webgl) and, at the end, the largest sensor
// age the page showed (its sensors table). Exit status 0 when the page went live.

import { mkdirSync } from "node:fs";
import { dirname } from "node:path";
import { parseArgs } from "node:util";
import { openBrowser, reportRun } from "./browser.mjs";

const { values: opt } = parseArgs({
  options: {
    url: { type: "string", default: "http://127.0.0.1:8080/" },
    seconds: { type: "string", default: "20" },
    screenshot: { type: "string" },
    "timeout-s": { type: "string", default: "60" },
  },
});
const result = { ok: false };
const browser = await openBrowser();
await reportRun(browser, result, async () => {
  const page = browser.context.pages()[0] ?? (await browser.context.newPage());
  await page.goto(opt.url, { timeout: Number(opt["timeout-s"]) * 1000 });
  await page.waitForFunction(() => document.body.dataset.link === "live", null, { timeout: Number(opt["timeout-s"]) * 1000 });
  const counts = () => page.evaluate(() => ({ frames: window.snakesenseViewer.perf.framesReceived, raf: window.snakesenseViewer.perf.rafCount, t: performance.now() }));
  const before = await counts();
  await page.waitForTimeout(Number(opt.seconds) * 1000);
  const after = await counts();
  const dt = (after.t - before.t) / 1000;
  result.seconds = Math.round(dt * 100) / 100;
  result.frames_received_per_s = Math.round(((after.frames - before.frames) / dt) * 10) / 10;
  result.raf_per_s = Math.round(((after.raf - before.raf) / dt) * 10) / 10;
  Object.assign(result, await page.evaluate(() => ({ renderer: document.body.dataset.renderer, webgl: document.body.dataset.webgl, health: document.getElementById("health").textContent })));
  if (opt.screenshot) {
    mkdirSync(dirname(opt.screenshot), { recursive: true });
    await page.screenshot({ path: opt.screenshot });
    result.screenshot = opt.screenshot;
  }
});
