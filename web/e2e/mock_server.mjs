#!/usr/bin/env node
// A stand-in for `snakesense run` speaking the server API v1 (docs/api.md): /api/robot,
// /api/frame, /ws with pause/resume/record/calibrate, and the built viewer from
// ../src/snakesense/live/static. For developing and looking at the viewer without the Python
// pipeline: the robot moves by its own smooth joint trajectories (forward kinematics here,
// in the conventions of docs/conventions.md), with made-up sensor health.
//
//   node e2e/mock_server.mjs --modules 50 [--port 8080] [--rate 100] [--token T]
//        [--stale-sensor K] [--missing-sensor K] [--twist-sensor K] [--static DIR]

import { createReadStream, existsSync, statSync } from "node:fs";
import { createServer } from "node:http";
import { extname, join, normalize, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { parseArgs } from "node:util";
import { WebSocketServer } from "ws";

const { values: opt } = parseArgs({
  options: {
    modules: { type: "string", default: "10" },
    host: { type: "string", default: "127.0.0.1" },
    port: { type: "string", default: "8080" },
    rate: { type: "string", default: "100" },
    d1: { type: "string", default: "25" },
    d2: { type: "string", default: "25" },
    "tool-z": { type: "string", default: "40" },
    "joint-order": { type: "string", default: "yx" },
    token: { type: "string" },
    static: { type: "string", default: fileURLToPath(new URL("../../src/snakesense/live/static/", import.meta.url)) },
    "stale-sensor": { type: "string" }, // this sensor goes stale for 2 s every 8 s
    "missing-sensor": { type: "string" }, // this sensor is never heard (NaN above it)
    "twist-sensor": { type: "string" }, // this sensor shows a large twist (disturbed heading)
    seed: { type: "string", default: "1" },
  },
});
const n = Number(opt.modules), rateHz = Number(opt.rate), order = opt["joint-order"];
const d1 = Array(n).fill(Number(opt.d1)), d2 = Array(n).fill(Number(opt.d2));
const tool = { xyz_mm: [0, 0, Number(opt["tool-z"])], rpy_deg: [0, 0, 0] };
const staleSensor = opt["stale-sensor"] === undefined ? -1 : Number(opt["stale-sensor"]);
const missingSensor = opt["missing-sensor"] === undefined ? -1 : Number(opt["missing-sensor"]);
const twistSensor = opt["twist-sensor"] === undefined ? -1 : Number(opt["twist-sensor"]);

// ---- motion: every joint angle a sum of two sinusoids (seeded); the whole robot bends
// about as much for any n (amplitudes ~ 1/n beyond 5 modules) ----
let seed = Number(opt.seed) >>> 0;
const rand = () => {
  seed = (seed + 0x6d2b79f5) >>> 0;
  let t = Math.imul(seed ^ (seed >>> 15), seed | 1);
  t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
  return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
};
const waves = Array.from({ length: n * 2 }, () =>
  Array.from({ length: 2 }, () => ({ a: (4 + 14 * rand()) * Math.min(1, 12 / n), f: 0.05 + 0.3 * rand(), p: 2 * Math.PI * rand() })),
);
const jointAngles = (t) => waves.map((ws) => ws.reduce((s, w) => s + w.a * Math.sin(2 * Math.PI * w.f * t + w.p), 0));

// ---- kinematics (row-major 3x3) ----
const D = Math.PI / 180;
const mul = (a, b) => {
  const o = new Array(9);
  for (let r = 0; r < 3; r++) for (let c = 0; c < 3; c++) o[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
  return o;
};
const rx = (deg) => { const c = Math.cos(deg * D), s = Math.sin(deg * D); return [1, 0, 0, 0, c, -s, 0, s, c]; };
const ry = (deg) => { const c = Math.cos(deg * D), s = Math.sin(deg * D); return [c, 0, s, 0, 1, 0, -s, 0, c]; };
const rz = (deg) => { const c = Math.cos(deg * D), s = Math.sin(deg * D); return [c, -s, 0, s, c, 0, 0, 0, 1]; };
const rpyToR = ([r, p, y]) => mul(rz(y), mul(ry(p), rx(r)));
const rToRpy = (m) => {
  const cp = Math.hypot(m[0], m[3]);
  if (cp <= 1e-12) return [0, Math.atan2(-m[6], cp) / D, Math.atan2(-m[1], m[4]) / D];
  return [Math.atan2(m[7], m[8]) / D, Math.atan2(-m[6], cp) / D, Math.atan2(m[3], m[0]) / D];
};
const along = (p, R, d) => [p[0] + R[2] * d, p[1] + R[5] * d, p[2] + R[8] * d];
const r6 = (x) => Math.round(x * 1e6) / 1e6;

let seq = 0, paused = false, recording = false, latest = null;
const t0 = performance.now();

function makeFrame() {
  const t_s = (performance.now() - t0) / 1000;
  const q = jointAngles(t_s);
  let R = [1, 0, 0, 0, 1, 0, 0, 0, 1], p = [0, 0, 0];
  const joints_deg = [], platforms = [];
  for (let j = 0; j < n; j++) {
    const tx = q[2 * j], ty = q[2 * j + 1];
    p = along(p, R, d1[j]);
    R = mul(R, order === "yx" ? mul(ry(ty), rx(tx)) : mul(rx(tx), ry(ty)));
    p = along(p, R, d2[j]);
    joints_deg.push([r6(tx), r6(ty)]);
    platforms.push({ xyz_mm: p.map(r6), rpy_deg: rToRpy(R).map(r6) });
  }
  const Rg = mul(R, rpyToR(tool.rpy_deg));
  const gp = [0, 1, 2].map((k) => p[k] + R[3 * k] * tool.xyz_mm[0] + R[3 * k + 1] * tool.xyz_mm[1] + R[3 * k + 2] * tool.xyz_mm[2]);
  const g = { xyz_mm: gp.map(r6), rpy_deg: rToRpy(Rg).map(r6) };
  const staleNow = staleSensor >= 0 && t_s % 8 > 6;
  const sensors = Array.from({ length: n + 1 }, (_, i) => {
    const missing = i === missingSensor, stale = i === staleSensor && staleNow;
    return {
      platform: i,
      age_ms: missing ? null : r6(stale ? 80 + (t_s % 8 - 6) * 1000 : 10 * rand()),
      status: missing ? "missing" : stale ? "stale" : "ok",
      twist_deg: i === 0 || missing || i === missingSensor + 1 ? null : r6(i === twistSensor ? 7 + rand() : 0.6 * (rand() - 0.5)),
    };
  });
  if (missingSensor >= 0) {
    // as the pipeline does: the missing sensor's joints and every pose above it are unknown
    for (let j = Math.max(0, missingSensor - 1); j < Math.min(n, missingSensor + 1); j++) joints_deg[j] = [null, null];
    for (let j = Math.max(0, missingSensor - 1); j < n; j++) platforms[j] = { xyz_mm: [null, null, null], rpy_deg: [null, null, null] };
    g.xyz_mm = [null, null, null];
    g.rpy_deg = [null, null, null];
  }
  return {
    // t_s on a source clock that did not start at 0 (like time.monotonic()); run_s since the start
    t_s: r6(5000 + t_s), run_s: r6(t_s), seq: seq++, joints_deg, platforms, g, sensors,
    latency_ms: r6(0.2 + 0.1 * rand()), degraded: sensors.some((s) => s.status !== "ok"), paused, recording,
  };
}

// ---- HTTP ----
const robotDoc = {
  api_version: 1, name: `mock-n${n}`, modules: n, d1_mm: d1, d2_mm: d2, joint_order: order, joint_limit_deg: 90, tool,
  sensors: Array.from({ length: n + 1 }, (_, i) => ({ platform: i, node: i, port: null, can_id: null, rpy_deg: [0, 0, 0] })),
  rate_hz: rateHz, max_age_ms: 50,
};
const TYPES = { ".html": "text/html; charset=utf-8", ".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml", ".png": "image/png" };
const staticDir = resolve(opt.static);

function authorised(req, url) {
  if (opt.token === undefined) return true;
  return url.searchParams.get("token") === opt.token || req.headers.authorization === `Bearer ${opt.token}`;
}

const json = (res, status, body) => {
  res.writeHead(status, { "content-type": "application/json", "cache-control": "no-store" });
  res.end(JSON.stringify(body));
};

const server = createServer((req, res) => {
  const url = new URL(req.url, "http://x");
  // (the real server guards the page too, and sets a cookie for its assets; the mock guards the API)
  if (url.pathname.startsWith("/api/") && !authorised(req, url)) return json(res, 401, { error: "a token is needed" });
  if (url.pathname === "/api/robot") return json(res, 200, robotDoc);
  if (url.pathname === "/api/frame") return latest ? json(res, 200, latest) : json(res, 503, { error: "no frame yet" });
  const path = normalize(join(staticDir, url.pathname === "/" ? "index.html" : url.pathname));
  if (!path.startsWith(staticDir) || !existsSync(path) || !statSync(path).isFile()) {
    res.writeHead(404).end("not found\n");
    return;
  }
  res.writeHead(200, { "content-type": TYPES[extname(path)] ?? "application/octet-stream" });
  createReadStream(path).pipe(res);
});

const wss = new WebSocketServer({ noServer: true });
server.on("upgrade", (req, socket, head) => {
  const url = new URL(req.url, "http://x");
  if (url.pathname !== "/ws" || !authorised(req, url)) {
    socket.end("HTTP/1.1 401 Unauthorized\r\n\r\n");
    return;
  }
  wss.handleUpgrade(req, socket, head, (ws) => {
    if (latest) ws.send(JSON.stringify(latest));
    ws.on("message", (data) => {
      let cmd;
      try {
        cmd = JSON.parse(String(data));
      } catch {
        return ws.send(JSON.stringify({ reply: null, ok: false, error: "not JSON" }));
      }
      const reply = (extra) => ws.send(JSON.stringify({ reply: cmd.cmd, ...extra }));
      if (cmd.cmd === "pause" || cmd.cmd === "resume") {
        paused = cmd.cmd === "pause";
        reply({ ok: true, paused });
        if (paused && latest) broadcast((latest = { ...latest, paused: true }));
      } else if (cmd.cmd === "record") {
        recording = cmd.on === true;
        reply({ ok: true, recording, dir: "/tmp/mock-recording" });
      } else if (cmd.cmd === "calibrate") {
        // like the server: the reply when the frames are in (here at once), the twist before and after
        const twist = (k) => Array.from({ length: n }, (_, j) => k * (j % 3) * 0.5);
        reply({ ok: true, file: "/tmp/mock-recording/calibration-mock.toml", frames: 300, twist_before_deg: twist(1), twist_after_deg: twist(0) });
      }
      else reply({ ok: false, error: `unknown command ${JSON.stringify(cmd.cmd)}` });
    });
  });
});

function broadcast(frame) {
  const text = JSON.stringify(frame);
  for (const ws of wss.clients) if (ws.readyState === 1 && ws.bufferedAmount < 1 << 20) ws.send(text);
}

setInterval(() => {
  if (paused) return;
  latest = makeFrame();
  broadcast(latest);
}, 1000 / rateHz);

server.listen(Number(opt.port), opt.host, () => {
  const { port } = server.address();
  console.log(`mock snakesense server: http://${opt.host}:${port}/${opt.token ? `?token=${opt.token}` : ""} (n = ${n}, ${rateHz} Hz)`);
});
for (const sig of ["SIGINT", "SIGTERM"]) process.on(sig, () => process.exit(0));
