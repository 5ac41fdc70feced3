#!/usr/bin/env node
// End-to-end test of the viewer in real headless Chromium against a running server
// (`snakesense run ...` from tests/test_browser.py, or e2e/mock_server.mjs by hand):
//
//   node e2e/viewer.e2e.mjs --url http://127.0.0.1:8080/ [--screenshot build/e2e/viewer.png]
//        [--perf-s 5] [--restart] [--timeout-s 60]
//
// 1. the page connects, shows WebGL and live frames (data-seq advancing);
// 2. Calibrate shows the server's reply;
// 3. Pause freezes the frame; the G pose the page shows (data-g-*-mm at full precision) is
//    compared with GET /api/frame of the same seq: within 0.01 mm (and 0.01 deg);
// 4. the screenshot; Resume and frames advance again;
//    Record starts a recording (the frames say so, the button reads "Stop recording"), and
//    stops it again: the server's replies are in result.record;
// 5. --perf-s: rAF intervals and the CPU time per shown frame over that many seconds;
// 6. --expect-token: every /api request and /ws connection of the page carries the page
//    URL's token (?token=...), so that the page works on a non-local bind;
// 7. --restart: prints "RESTART", waits for "RESTARTED" on stdin (the caller restarts the
//    server), then checks that the page reconnected by itself and shows the new run's frames.
// The 3D pane (Chromium runs with --disable-gpu: WebGL on SwiftShader, e2e/browser.mjs) is
// never left blank: --slow-robot-ms delays /api/robot and the pane must say what it waits
// for before the robot comes; once live, pixels of the page's own screenshot of the pane must
// show the drawing, G and everything it can reach must be in view (--watch-s: G over that many
// seconds), the time shown must be the run's (run_s); a lost WebGL context must be said in the
// pane and drawn again when restored (while paused). --no-webgl: Chromium cannot start WebGL
// at all: the pane must say why and the numbers must still update. --pick-robot NAME (a server of
// `snakesense view` with several robots on Zenoh): the robot picker must list NAME; choosing it must
// bring the page back live on that robot (its name, its joints); the other steps are left out.
// The last line of stdout is "RESULT " + JSON. Exit status 0 = all checks passed.

import { mkdirSync } from "node:fs";
import { dirname } from "node:path";
import { createInterface } from "node:readline";
import { parseArgs } from "node:util";
import { openBrowser } from "./browser.mjs";
import { paneInk, reachInView } from "./pane.mjs";

const { values: opt } = parseArgs({
  options: {
    url: { type: "string", default: "http://127.0.0.1:8080/" },
    screenshot: { type: "string" },
    "perf-s": { type: "string", default: "0" },
    restart: { type: "boolean", default: false },
    "expect-token": { type: "boolean", default: false },
    "timeout-s": { type: "string", default: "60" },
    "slow-robot-ms": { type: "string", default: "0" },
    "watch-s": { type: "string", default: "1" },
    "no-webgl": { type: "boolean", default: false },
    "pick-robot": { type: "string" },
    width: { type: "string", default: "1400" },
    height: { type: "string", default: "860" },
  },
});
const TIMEOUT_MS = Number(opt["timeout-s"]) * 1000;
const TOLERANCE_MM = 0.01, TOLERANCE_DEG = 0.01;
const result = { ok: false, checks: [] };
const log = (...a) => console.error("[e2e]", ...a);

function check(name, ok, detail = {}) {
  result.checks.push({ name, ok, ...detail });
  log(ok ? "ok  " : "FAIL", name, JSON.stringify(detail));
  if (!ok) throw new Error(`check failed: ${name} ${JSON.stringify(detail)}`);
}

const readG = (page) =>
  page.$eval("#g-pose", (e) => {
    const d = e.dataset;
    return {
      seq: d.seq === undefined ? null : Number(d.seq),
      paused: d.paused === "true",
      xyz_mm: [Number(d.gXMm), Number(d.gYMm), Number(d.gZMm)],
      rpy_deg: [Number(d.gRollDeg), Number(d.gPitchDeg), Number(d.gYawDeg)],
    };
  });

async function waitSeqAdvance(page, steps, what) {
  const first = (await readG(page)).seq;
  await page.waitForFunction(
    ([from, k]) => {
      const s = document.getElementById("g-pose")?.dataset.seq;
      return s !== undefined && (from === null ? true : Number(s) >= from + k || Number(s) < from);
    },
    [first, steps],
    { timeout: TIMEOUT_MS, polling: 50 },
  );
  const g = await readG(page);
  check(what, g.seq !== null, { from: first, to: g.seq });
  return g;
}

function percentile(sorted, q) {
  if (sorted.length === 0) return NaN;
  const i = Math.min(sorted.length - 1, Math.max(0, Math.round(q * (sorted.length - 1))));
  return sorted[i];
}

async function measure(page, seconds) {
  const before = await page.evaluate(() => ({ raf: window.snakesenseViewer.perf.rafCount, work: window.snakesenseViewer.perf.workCount, frames: window.snakesenseViewer.perf.framesReceived }));
  await page.waitForTimeout(seconds * 1000);
  const after = await page.evaluate(() => {
    const p = window.snakesenseViewer.perf;
    return { raf: p.rafCount, work: p.workCount, frames: p.framesReceived, rafMs: Array.from(p.rafIntervalMs), workMs: Array.from(p.workMs) };
  });
  const take = (ring, count, newCount) => {
    const k = Math.min(count, ring.length);
    const out = [];
    for (let i = newCount - k; i < newCount; i++) out.push(ring[((i % ring.length) + ring.length) % ring.length]);
    return out.sort((a, b) => a - b);
  };
  const raf = take(after.rafMs, after.raf - before.raf, after.raf);
  const work = take(after.workMs, after.work - before.work, after.work);
  const r2 = (x) => Math.round(x * 100) / 100;
  return {
    seconds,
    raf_per_s: r2((after.raf - before.raf) / seconds),
    frames_received_per_s: r2((after.frames - before.frames) / seconds),
    shown_per_s: r2((after.work - before.work) / seconds),
    raf_interval_ms: { p50: r2(percentile(raf, 0.5)), p95: r2(percentile(raf, 0.95)), max: r2(raf.at(-1) ?? NaN) },
    work_ms: { p50: r2(percentile(work, 0.5)), p99: r2(percentile(work, 0.99)), max: r2(work.at(-1) ?? NaN), samples: work.length },
  };
}

async function main() {
  const webgl = !opt["no-webgl"];
  const browser = await openBrowser({ width: Number(opt.width), height: Number(opt.height), webgl });
  const errors = [];
  let pausedByUs = false;
  const page = browser.context.pages()[0] ?? (await browser.context.newPage());
  try {
    page.on("pageerror", (e) => errors.push(`pageerror: ${e.message}`));
    const calls = []; // the page's own /api requests and /ws connections
    page.on("request", (r) => /\/api\//.test(new URL(r.url()).pathname) && calls.push(r.url()));
    page.on("websocket", (ws) => calls.push(ws.url()));
    page.on("console", (m) => {
      const expected = /Failed to load resource|WebSocket connection to/.test(m.text()) || (!webgl && /THREE\.WebGLRenderer: .*WebGL context/.test(m.text()));
      if (m.type() === "error" && !expected) errors.push(`console: ${m.text()}`);
    });
    const slowMs = Number(opt["slow-robot-ms"]);
    if (slowMs > 0) await page.route(/\/api\/robot/, (route) => setTimeout(() => route.continue().catch(() => {}), slowMs));
    await page.goto(opt.url, { timeout: TIMEOUT_MS, waitUntil: "domcontentloaded" });
    if (slowMs > 0) {
      // the robot is not there yet: the pane must say what it waits for (an empty pane says nothing)
      const early = await page.evaluate(() => {
        const st = document.getElementById("view-status"), er = document.getElementById("view-error");
        const shown = (e) => e !== null && !e.hidden && e.getClientRects().length > 0 && (e.textContent ?? "").trim() !== "";
        return { status: shown(st) ? st.textContent : null, error: shown(er) ? er.textContent : null, link: document.body.dataset.link };
      });
      early.ink = await paneInk(page);
      result.early = early;
      check("before the robot comes, the 3D pane says what it waits for", early.status !== null || early.error !== null, early);
    }
    await page.waitForFunction(() => document.body.dataset.link === "live", null, { timeout: TIMEOUT_MS });
    check("page connected", true, { link: "live" });
    await waitSeqAdvance(page, 5, "live frames (data-seq advances)");
    {
      const token = new URL(opt.url).searchParams.get("token");
      const statusUrl = new URL("api/status", opt.url);
      if (token) statusUrl.searchParams.set("token", token);
      const response = await fetch(statusUrl); // snakesense run's; the mock server (e2e/mock_server.mjs) has none
      const binaryClients = response.ok ? (await response.json()).binary_clients : "no /api/status";
      const encoding = await page.evaluate(() => ({ page: document.body.dataset.encoding, handled: window.snakesenseViewer.handler.handled }));
      check("the page asks for binary frames (/ws?encoding=binary)", encoding.page === "binary" && encoding.handled > 0 && (!response.ok || binaryClients >= 1), { ...encoding, binary_clients: binaryClients });
    }
    if (webgl) {
      check("WebGL available", (await page.evaluate(() => document.body.dataset.webgl)) === "ok");
      await page.waitForFunction(() => document.body.dataset.view === "robot", null, { timeout: TIMEOUT_MS });
      const drawn = await page.evaluate(() => {
        const s = window.snakesenseViewer.stats;
        return { renders: s.frames, calls: s.lastDrawCalls, triangles: s.lastTriangles, lines: s.lastLines, renderer: document.body.dataset.renderer };
      });
      // discs + joints (2 instanced meshes), G, axes, backbone, trail, grid, world axes
      check("the 3D view draws the robot", drawn.renders > 1 && drawn.calls >= 7 && drawn.triangles > 100 && drawn.lines > 10, drawn);
      const ink = await paneInk(page);
      result.ink = ink;
      check("the 3D pane is not empty (pixels of the page's screenshot), with no message over it", ink.fraction > 0.01 && ink.fraction < 0.5 && ink.status === null, ink);
      result.reach = await reachInView(page, Number(opt["watch-s"]));
      check("G and everything it can reach are in view", result.reach.ok, result.reach);
    } else {
      const pane = await page.evaluate(() => ({ webgl: document.body.dataset.webgl, error: document.getElementById("view-error").hidden ? null : document.getElementById("view-error").textContent, status: document.getElementById("view-status").hidden ? null : document.getElementById("view-status").textContent }));
      result.pane = pane;
      check("without WebGL the 3D pane says why", pane.webgl === "failed" && /could not start WebGL/.test(pane.error ?? "") && pane.status === null, pane);
      const a = await readG(page);
      await waitSeqAdvance(page, 10, "without WebGL: frames still come");
      const b = await readG(page);
      const numbers = await page.$$eval("#g-x, #g-y, #g-z", (es) => es.map((e) => e.textContent));
      check("without WebGL the numbers still update", b.seq > a.seq && numbers.every((t) => /^-?\d+\.\d\d$/.test(t ?? "")), { from: a.seq, to: b.seq, numbers });
    }
    const time = await page.evaluate(() => ({ flags: document.getElementById("flags").textContent, run_s: Number(document.getElementById("g-pose").dataset.runS), t_s: Number(document.getElementById("g-pose").dataset.tS) }));
    result.time = time;
    check("the time shown is the run's (run_s), not the source's clock", /^run \d/.test(time.flags ?? "") && time.run_s >= 0 && time.run_s < 600, time);

    if (opt["pick-robot"]) {
      const name = opt["pick-robot"];
      await page.waitForFunction(() => !document.getElementById("robot-picker").hidden, null, { timeout: TIMEOUT_MS });
      const listed = await page.$$eval("#robot-select option", (os) => os.map((o) => o.value));
      check("the robot picker lists the robots on the network", listed.includes(name), { listed });
      const before = await page.evaluate(() => ({ connects: window.snakesenseViewer.perf.connects, name: document.getElementById("robot-name").textContent, joints: document.getElementById("joints-body").rows.length }));
      await page.selectOption("#robot-select", name);
      await page.waitForFunction(
        ([n, c]) => document.getElementById("robot-name").textContent.startsWith(`${n} `) && window.snakesenseViewer.perf.connects > c && document.body.dataset.link === "live",
        [name, before.connects],
        { timeout: TIMEOUT_MS, polling: 100 },
      );
      await waitSeqAdvance(page, 5, "frames of the robot picked");
      const after = await page.evaluate(() => ({ name: document.getElementById("robot-name").textContent, joints: document.getElementById("joints-body").rows.length, message: document.getElementById("message").textContent, picked: document.getElementById("robot-select").value }));
      result.pick = { before, after };
      check("the page shows the robot picked", after.name.startsWith(`${name} `) && after.picked === name && after.joints !== before.joints, result.pick);
      check("no errors in the page", errors.length === 0, { errors });
      result.ok = true;
      return;
    }

    if (Number(opt["perf-s"]) > 0) {
      result.perf = await measure(page, Number(opt["perf-s"]));
      result.perf.modules = await page.evaluate(() => document.getElementById("joints-body").rows.length);
      log("perf", JSON.stringify(result.perf));
    }

    await page.click("#calibrate");
    // "calibrate: hold ..." while the frames come in, then the reply (applied, or why not)
    await page.waitForFunction(() => /^calibrate: (?!hold)/.test(document.getElementById("message").textContent ?? ""), null, { timeout: TIMEOUT_MS });
    check("calibrate shows the server's reply", true, { message: await page.textContent("#message") });

    await page.click("#pause");
    pausedByUs = true;
    await page.waitForFunction(() => document.getElementById("g-pose").dataset.paused === "true", null, { timeout: TIMEOUT_MS });
    const shown = await readG(page);
    await page.waitForTimeout(400); // paused: the page must stay on that frame
    const still = await readG(page);
    check("pause freezes the frame", still.seq === shown.seq, { seq: shown.seq, later: still.seq });
    if (webgl) {
      // a lost WebGL context (the graphics process restarted) while paused: said in the pane, drawn again once back
      await page.evaluate(() => window.snakesenseViewer.renderer.forceContextLoss());
      await page.waitForFunction(() => document.body.dataset.webgl === "lost", null, { timeout: TIMEOUT_MS });
      const lost = await page.evaluate(() => (document.getElementById("view-status").hidden ? null : document.getElementById("view-status").textContent));
      check("a lost WebGL context is said in the pane", /lost its WebGL context/.test(lost ?? ""), { status: lost });
      await page.evaluate(() => window.snakesenseViewer.renderer.forceContextRestore());
      await page.waitForFunction(() => document.body.dataset.webgl === "ok" && document.body.dataset.view === "robot", null, { timeout: TIMEOUT_MS });
      const back = await paneInk(page);
      check("restored while paused, the 3D pane is drawn again", back.fraction > 0.01 && back.fraction < 0.5 && back.status === null, back);
      if (opt.screenshot) await page.screenshot({ path: opt.screenshot.replace(/\.png$/, "-restored.png") });
    }
    const token = new URL(opt.url).searchParams.get("token");
    const api = new URL("api/frame", opt.url);
    if (token) api.searchParams.set("token", token);
    const response = await fetch(api, { headers: { accept: "application/json" } });
    const frame = await response.json();
    check("GET /api/frame", response.status === 200, { status: response.status });
    const dMm = Math.max(...frame.g.xyz_mm.map((v, k) => Math.abs(v - shown.xyz_mm[k])));
    const dDeg = Math.max(...frame.g.rpy_deg.map((v, k) => Math.abs(v - shown.rpy_deg[k])));
    result.g = { seq: shown.seq, page_xyz_mm: shown.xyz_mm, api_xyz_mm: frame.g.xyz_mm, page_rpy_deg: shown.rpy_deg, api_rpy_deg: frame.g.rpy_deg, max_diff_mm: dMm, max_diff_deg: dDeg };
    check("page and /api/frame show the same frame", frame.seq === shown.seq, { page: shown.seq, api: frame.seq });
    check(`G on the page = /api/frame within ${TOLERANCE_MM} mm, ${TOLERANCE_DEG} deg`, dMm <= TOLERANCE_MM && dDeg <= TOLERANCE_DEG, { max_diff_mm: dMm, max_diff_deg: dDeg });
    const text = await page.$$eval("#g-x, #g-y, #g-z", (es) => es.map((e) => Number(e.textContent)));
    check("the G panel shows the same numbers (2 decimals)", text.every((v, k) => Math.abs(v - frame.g.xyz_mm[k]) <= 0.005 + 1e-9), { text });

    if (opt.screenshot) {
      mkdirSync(dirname(opt.screenshot), { recursive: true });
      await page.screenshot({ path: opt.screenshot });
      result.screenshot = opt.screenshot;
      log("screenshot", opt.screenshot);
    }

    await page.click("#pause"); // now "Resume"
    pausedByUs = false;
    await page.waitForFunction(() => document.getElementById("g-pose").dataset.paused === "false", null, { timeout: TIMEOUT_MS });
    await waitSeqAdvance(page, 5, "resume: frames advance again");

    const messageMatches = (re) =>
      page.waitForFunction((src) => new RegExp(src).test(document.getElementById("message").textContent ?? ""), re.source, { timeout: TIMEOUT_MS });
    await page.click("#record");
    await messageMatches(/^record: ok \(recording true/);
    await page.waitForFunction(() => document.getElementById("record").textContent === "Stop recording", null, { timeout: TIMEOUT_MS });
    const started = await page.textContent("#message");
    await waitSeqAdvance(page, 20, "frames while recording");
    await page.click("#record");
    await messageMatches(/^record: ok \(recording false/);
    await page.waitForFunction(() => document.getElementById("record").textContent === "Record", null, { timeout: TIMEOUT_MS });
    result.record = { start: started, stop: await page.textContent("#message") };
    check("Record starts and stops a recording", true, result.record);

    if (opt.restart) {
      const connects = await page.evaluate(() => window.snakesenseViewer.perf.connects);
      const lines = createInterface({ input: process.stdin });
      const restarted = new Promise((resolve, reject) => {
        lines.on("line", (l) => l.trim() === "RESTARTED" && resolve());
        lines.on("close", () => reject(new Error("stdin closed before RESTARTED")));
      });
      console.log("RESTART");
      await restarted;
      lines.close();
      await page.waitForFunction((c) => window.snakesenseViewer.perf.connects > c && document.body.dataset.link === "live", connects, { timeout: TIMEOUT_MS, polling: 100 });
      check("reconnected by itself after the server restarted", true, { connects: await page.evaluate(() => window.snakesenseViewer.perf.connects) });
      await waitSeqAdvance(page, 5, "frames of the restarted server");
    }
    if (opt["expect-token"]) {
      const token = new URL(opt.url).searchParams.get("token");
      const withToken = calls.filter((u) => new URL(u).searchParams.get("token") === token);
      check("the page passes its token on to /api and /ws", token !== null && calls.some((u) => u.includes("/ws")) && withToken.length === calls.length, { calls: calls.length, with_token: withToken.length });
    }
    check("no errors in the page", errors.length === 0, { errors });
    result.ok = true;
  } finally {
    // a failed run leaves the server as it found it (pause is global)
    if (pausedByUs && (await page.textContent("#pause").catch(() => "")) === "Resume") {
      await page.click("#pause", { timeout: 2000 }).catch(() => {});
      await page.waitForTimeout(300);
    }
    // what the page said about its link, for the failure message
    result.link = await page.textContent("#link", { timeout: 1000 }).catch(() => null);
    await browser.close();
  }
}

main()
  .catch((e) => {
    result.error = e.message;
    log(e.stack);
  })
  .finally(() => {
    console.log("RESULT " + JSON.stringify(result));
    process.exitCode = result.ok ? 0 : 1;
  });
