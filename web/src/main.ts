// The viewer page: wires the connection, the 3D scene, the plot and the panels together.
// Per animation frame: show the newest frame only (older ones that arrived in between only
// feed G's trail and plot), render if anything changed; panels about 10 times a second.

import "./style.css";
import { Connection, browserDeps } from "./connection";
import { calibrateText, calibrationProgressText, replyText } from "./format";
import { Panels } from "./panels";
import { GPlot } from "./plot";
import { parseRobots, sameGeometry, type Frame, type RobotInfo, type RobotsInfo } from "./protocol";
import { PointRing } from "./ring";
import { probeRenderer, RobotScene } from "./scene";
import { apiUrl, encodingFromSearch, tokenFromSearch, wsUrl } from "./urls";

const PANEL_INTERVAL_MS = 100;
const PLOT_INTERVAL_MS = 50;
const TRAIL_WINDOW_S = 5;
const PLOT_WINDOW_S = 10;
const PERF_SAMPLES = 600;
const ROBOTS_INTERVAL_MS = 2000; // the robots on the network (GET /api/robots) are looked at this often

const panels = new Panels();
const canvas = document.getElementById("view") as HTMLCanvasElement;
const viewStatus = document.getElementById("view-status")!; // what the 3D pane waits for, until it shows the robot
const viewError = document.getElementById("view-error")!;
let scene: RobotScene | null = null;
let linkText = "connecting";

/** The pane's message: why it does not show the robot yet (null: it does). */
function setViewStatus(text: string | null): void {
  viewStatus.hidden = text === null;
  if (text !== null && viewStatus.textContent !== text) viewStatus.textContent = text;
  document.body.dataset.view = text === null ? "robot" : "waiting";
}

try {
  const gpu = probeRenderer();
  document.body.dataset.renderer = gpu.name;
  scene = new RobotScene(canvas, !gpu.software);
  document.body.dataset.webgl = "ok";
  setViewStatus(`waiting for the robot from the server (${linkText})`);
  scene.onContext = (ok) => {
    document.body.dataset.webgl = ok ? "ok" : "lost";
    if (!ok) setViewStatus("the 3D view lost its WebGL context (the browser's graphics process restarted?); waiting for it to come back; the numbers still update");
  };
} catch (e) {
  document.body.dataset.webgl = "failed";
  setViewStatus(null);
  viewError.textContent =
    `3D view unavailable: this browser could not start WebGL (${(e as Error).message}). ` +
    "Turn on hardware acceleration, or allow a software renderer (Chromium: without --disable-software-rasterizer). The numbers still update.";
  viewError.hidden = false;
  document.body.dataset.view = "unavailable";
}
const plot = new GPlot(document.getElementById("plot") as HTMLCanvasElement, PLOT_WINDOW_S);
const trailRing = new PointRing(1024); // >= TRAIL_WINDOW_S at one point per 10 ms
const plotRing = new PointRing(2048); // >= PLOT_WINDOW_S at one point per 5 ms

let robot: RobotInfo | null = null;
// The newest frame received. A binary frame is the decoder's one object, rewritten in place by the
// next message: what is shown is told by counting frames received, not by the object.
let latest: Frame | null = null;
let received = 0; // frames received (this robot)
let latestSeq = -1;
let shown = 0; // `received` when the 3D view was last updated (0: never)
let panelShown = 0; // ... the panels
let trailDirty = false; // new G points since the trail was drawn
let plotDirty = false; // ... since the plot was drawn
let paused = false;
let recording = false;

// Performance counters, read by e2e/viewer.e2e.mjs: rAF intervals and CPU time per shown frame.
const perf = {
  rafIntervalMs: new Float64Array(PERF_SAMPLES),
  workMs: new Float64Array(PERF_SAMPLES), // scene update + trail + render, CPU side
  rafCount: 0,
  workCount: 0,
  framesReceived: 0,
  connects: 0, // times the link went live (a reconnect after a server restart adds one)
};
// For tools and the end-to-end test: the counters, and where a point (mm, P0) is in the view.
(window as unknown as { snakesenseViewer: unknown }).snakesenseViewer = {
  perf,
  stats: scene?.stats ?? null,
  project: (xyz_mm: number[]) => scene?.project(xyz_mm) ?? null,
  renderer: scene?.renderer ?? null,
};

const token = tokenFromSearch(location.search);
const encoding = encodingFromSearch(location.search);
document.body.dataset.encoding = encoding;
const connection = new Connection({ robot: apiUrl(location, "robot", token), ws: wsUrl(location, token, encoding) }, browserDeps(), {
  state: (state, detail) => {
    if (state === "live") perf.connects++;
    panels.setLink(state, detail);
    linkText = detail ? `${state}: ${detail}` : state;
    if (scene !== null && robot === null) setViewStatus(`waiting for the robot from the server (${linkText})`);
  },
  robot: (r) => {
    if (robot === null || !sameGeometry(robot, r)) scene?.setRobot(r);
    robot = r;
    panels.setRobot(r);
    trailRing.clear();
    plotRing.clear();
    latest = null;
    received = shown = panelShown = 0;
    latestSeq = -1;
  },
  frame: (f) => {
    if (f.seq < latestSeq) {
      trailRing.clear(); // a new run: the old path is not this one's
      plotRing.clear();
    }
    latest = f;
    latestSeq = f.seq;
    received++;
    perf.framesReceived++;
    const p = f.g.xyz_mm;
    if (Number.isFinite(p[0] + p[1] + p[2])) {
      trailRing.push(f.t_s, p[0], p[1], p[2], 0.01);
      plotRing.push(f.t_s, p[0], p[1], p[2], 0.005);
      trailDirty = plotDirty = true;
    }
    paused = f.paused;
    recording = f.recording;
    if (f.calibration !== undefined) {
      const text = calibrationProgressText(f.calibration);
      if (text !== calibrationShown) panels.showMessage((calibrationShown = text));
    }
  },
  badMessage: (e) => panels.badMessage(e),
});

// the time in the /ws message handler: handlerMs (ring), handled (count); bench/bench_viewer.py
(window as unknown as { snakesenseViewer: { handler: Connection } }).snakesenseViewer.handler = connection;

let calibrationShown = "";
const CALIBRATE_S = 3; // the live calibration holds still this long (docs/api.md, "calibrate")

async function send(cmd: { cmd: string; [k: string]: unknown }, timeoutMs?: number): Promise<void> {
  try {
    const reply = await connection.command(cmd, timeoutMs);
    panels.showMessage(cmd.cmd === "calibrate" ? calibrateText(reply) : replyText(cmd.cmd, reply), !reply.ok);
    if (reply.ok && (cmd.cmd === "pause" || cmd.cmd === "resume")) paused = cmd.cmd === "pause";
    if (reply.ok && cmd.cmd === "record") recording = cmd.on === true;
    panels.setControls(paused, recording);
  } catch (e) {
    panels.showMessage(`${cmd.cmd}: ${(e as Error).message}`, true);
  }
}

// an opened table is filled at once, not at the next new frame
for (const details of document.querySelectorAll("details")) details.addEventListener("toggle", () => (panelShown = 0));
panels.pauseButton.addEventListener("click", () => void send({ cmd: paused ? "resume" : "pause" }));
panels.recordButton.addEventListener("click", () => void send({ cmd: "record", on: !recording }));
document.getElementById("calibrate")!.addEventListener("click", () => {
  panels.showMessage((calibrationShown = "calibrate: hold the robot still in the reference pose (every platform parallel to the base)"));
  void send({ cmd: "calibrate", seconds: CALIBRATE_S }, (CALIBRATE_S + 10) * 1000);
});
document.getElementById("reset-view")!.addEventListener("click", () => scene?.resetView());

// The robot picker: with `snakesense view` (Zenoh), the robots alive on the network; choosing one sends
// `view` and the server, once it shows that robot, closes the link: the viewer reconnects and reads the
// new /api/robot. Hidden where there is no choice (one robot, or a server that shows its own run's).
const picker = document.getElementById("robot-picker")!;
const robotSelect = document.getElementById("robot-select") as HTMLSelectElement;
let robotsServed = true; // until /api/robots answers 404 (Zenoh off)

function showRobots(info: RobotsInfo): void {
  const names = info.robots.map((r) => r.name);
  if (info.showing !== null && !names.includes(info.showing)) names.unshift(info.showing); // shown, but gone
  picker.hidden = !info.switchable || names.length < 2;
  if (Array.from(robotSelect.options, (o) => o.value).join("\n") !== names.join("\n")) {
    robotSelect.replaceChildren(...names.map((name) => new Option(name, name)));
  }
  if (info.showing !== null && document.activeElement !== robotSelect) robotSelect.value = info.showing;
}

async function refreshRobots(): Promise<void> {
  try {
    const response = await fetch(apiUrl(location, "robots", token), { cache: "no-store" });
    if (response.status === 404) robotsServed = false;
    else if (response.ok) showRobots(parseRobots(await response.json()));
  } catch {
    /* the server is away: the link's state says so */
  }
}

robotSelect.addEventListener("change", () => void send({ cmd: "view", robot: robotSelect.value }, 12000));
window.setInterval(() => {
  if (robotsServed) void refreshRobots();
}, ROBOTS_INTERVAL_MS);
void refreshRobots();

let lastRaf = 0, lastPanels = 0, lastPlot = 0, lastRate = 0, receivedAtRate = 0, rafAtRate = 0;
function tick(now: number): void {
  requestAnimationFrame(tick);
  if (lastRaf > 0) perf.rafIntervalMs[perf.rafCount++ % PERF_SAMPLES] = now - lastRaf;
  lastRaf = now;
  const t0 = performance.now();
  let worked = false;
  if (scene !== null && robot !== null) {
    if (latest !== null && received !== shown) {
      scene.update(latest, robot.d1_mm);
      shown = received;
      worked = true;
    }
    if (trailDirty) scene.updateTrail(trailRing, TRAIL_WINDOW_S);
  }
  trailDirty = false;
  if (scene?.render()) worked = true;
  if (scene !== null && !viewStatus.hidden && scene.showsRobot) setViewStatus(null);
  if (worked && shown !== 0) perf.workMs[perf.workCount++ % PERF_SAMPLES] = performance.now() - t0;
  if (plotDirty && now - lastPlot >= PLOT_INTERVAL_MS) {
    plot.draw(plotRing);
    lastPlot = now;
    plotDirty = false;
  }
  if (now - lastPanels >= PANEL_INTERVAL_MS) {
    lastPanels = now;
    if (latest !== null && received !== panelShown) {
      panelShown = received;
      const states = panels.update(latest, paused); // also without a 3D view (`scene?.f(g())` would skip g)
      scene?.setPlatformStates(states);
    }
    panels.setControls(paused, recording);
  }
  if (now - lastRate >= 1000) {
    const dt = (now - lastRate) / 1000;
    if (lastRate > 0) panels.setRates((perf.framesReceived - receivedAtRate) / dt, (perf.rafCount - rafAtRate) / dt);
    lastRate = now;
    receivedAtRate = perf.framesReceived;
    rafAtRate = perf.rafCount;
  }
}

connection.start();
requestAnimationFrame(tick);
