#!/usr/bin/env node
// The viewer's script time per received frame, JSON against binary frames, in headless Chromium
// (bench/bench_viewer.py runs it next to `snakesense run`):
//
//   node e2e/handler.mjs --url http://127.0.0.1:8080/ --rounds 3 --seconds 10
//
// Each round opens the page once with ?encoding=json and once with ?encoding=binary (one page at
// a time, in turn), waits until it is live and warm, then reads the time the page spent in its
// /ws message handler for every message of the next --seconds: window.snakesenseViewer.handler
// (connection.ts: performance.now() around decode + check + the frame event). The page is made
// cross-origin isolated (COOP/COEP headers added to its responses here), so that performance.now()
// resolves 5 us instead of 100 us. The animation frames' work (perf.workMs: scene update and render)
// is reported beside it. Last line of stdout: "RESULT " + JSON.

import { parseArgs } from "node:util";
import { openBrowser, reportRun } from "./browser.mjs";

const { values: opt } = parseArgs({
  options: {
    url: { type: "string", default: "http://127.0.0.1:8080/" },
    rounds: { type: "string", default: "3" },
    seconds: { type: "string", default: "10" },
    "warmup-s": { type: "string", default: "3" },
    encodings: { type: "string", default: "json,binary" },
    "timeout-s": { type: "string", default: "60" },
  },
});
const timeout = Number(opt["timeout-s"]) * 1000;
const result = { ok: false, rounds: [] };
// a page whose responses this script fulfils has no address space of its own: Chromium's local network
// access checks would then block its WebSocket to 127.0.0.1
const browser = await openBrowser({ extraArgs: ["--disable-features=LocalNetworkAccessChecks"] });

async function measure(encoding) {
  const page = await browser.context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  await page.route("**/*", async (route) => {
    const response = await route.fetch();
    await route.fulfill({ response, headers: { ...response.headers(), "cross-origin-opener-policy": "same-origin", "cross-origin-embedder-policy": "require-corp" } });
  });
  try {
    const url = new URL(opt.url);
    url.searchParams.set("encoding", encoding);
    await page.goto(url.href, { timeout });
    await page.waitForFunction(() => document.body.dataset.link === "live" && window.snakesenseViewer.handler.handled > 0, null, { timeout });
    await page.waitForTimeout(Number(opt["warmup-s"]) * 1000);
    const start = await page.evaluate(() => ({ handled: window.snakesenseViewer.handler.handled, work: window.snakesenseViewer.perf.workCount, t: performance.now() }));
    await page.waitForTimeout(Number(opt.seconds) * 1000);
    const got = await page.evaluate(
      ([h0, w0]) => {
        const v = window.snakesenseViewer, c = v.handler, p = v.perf;
        const take = (ring, from, to) => {
          const out = [];
          for (let k = Math.max(from, to - ring.length); k < to; k++) out.push(ring[k % ring.length]);
          return out;
        };
        return {
          isolated: self.crossOriginIsolated,
          encoding: document.body.dataset.encoding,
          handler_ms: take(c.handlerMs, h0, c.handled),
          work_ms: take(p.workMs, w0, p.workCount),
          t: performance.now(),
          renderer: document.body.dataset.renderer,
        };
      },
      [start.handled, start.work],
    );
    got.seconds = (got.t - start.t) / 1000;
    got.errors = errors;
    return got;
  } finally {
    await page.close();
  }
}

await reportRun(browser, result, async () => {
  for (let r = 0; r < Number(opt.rounds); r++) {
    const round = {};
    for (const encoding of opt.encodings.split(",")) round[encoding] = await measure(encoding);
    result.rounds.push(round);
  }
});
