// The numbers beside the 3D view: status line, G pose, sensor health, joint angles, platform
// poses. Tables are built once per robot; update() (about 10 Hz) only rewrites the text of
// cells whose text changed. The G pose element carries the shown frame at full precision in
// data attributes (data-seq, data-t-s, data-g-x-mm, ...) for tools and the end-to-end test.

import { age, DASH, fixed, healthCounts, runTime, sensorRowState, type HealthCounts, type RowState } from "./format";
import type { Frame, RobotInfo } from "./protocol";
import type { LinkState } from "./connection";

function el<K extends keyof HTMLElementTagNameMap>(tag: K, className = "", text = ""): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  if (className) e.className = className;
  if (text) e.textContent = text;
  return e;
}

/** A table body of rows x cols cells whose text is rewritten only when it changes. */
class Cells {
  readonly rows: HTMLTableRowElement[] = [];
  private readonly cells: HTMLTableCellElement[][] = [];
  private readonly texts: string[][] = [];

  /** Whether the table can be seen (its <details> is open): a closed one is not updated. */
  readonly shown: () => boolean;

  constructor(tbody: HTMLTableSectionElement, rowLabels: string[], cols: number) {
    tbody.replaceChildren();
    const details = tbody.closest("details");
    this.shown = details === null ? () => true : () => details.open;
    for (const label of rowLabels) {
      const tr = el("tr");
      tr.appendChild(el("th", "", label));
      const row: HTMLTableCellElement[] = [];
      for (let c = 0; c < cols; c++) row.push(tr.appendChild(el("td", "", DASH)));
      tbody.appendChild(tr);
      this.rows.push(tr);
      this.cells.push(row);
      this.texts.push(new Array(cols).fill(DASH));
    }
  }

  set(r: number, c: number, text: string): void {
    if (this.texts[r][c] === text) return;
    this.texts[r][c] = text;
    this.cells[r][c].textContent = text;
  }
}

export const TWIST_WARN_DEG = 5; // |twist| above this highlights the sensor row (magnetic disturbance)

export class Panels {
  private readonly $ = (id: string) => {
    const e = document.getElementById(id);
    if (e === null) throw new Error(`index.html has no #${id}`);
    return e;
  };
  readonly link = this.$("link");
  readonly robotName = this.$("robot-name");
  readonly rate = this.$("rate");
  readonly latency = this.$("latency");
  readonly health = this.$("health");
  readonly flags = this.$("flags");
  readonly message = this.$("message");
  readonly gPose = this.$("g-pose");
  readonly gText = [this.$("g-x"), this.$("g-y"), this.$("g-z"), this.$("g-roll"), this.$("g-pitch"), this.$("g-yaw")];
  readonly pauseButton = this.$("pause") as HTMLButtonElement;
  readonly recordButton = this.$("record") as HTMLButtonElement;
  private joints: Cells | null = null;
  private platforms: Cells | null = null;
  private sensors: Cells | null = null;
  private readonly rowStates: RowState[] = [];
  private readonly counts: HealthCounts = { ok: 0, stale: 0, missing: 0, distrusted: 0, twist: 0 };
  private badMessages = 0;

  setRobot(robot: RobotInfo): void {
    const n = robot.modules;
    const name = `${robot.name} \u00b7 n = ${n} \u00b7 ${robot.joint_order}`;
    this.robotName.textContent = name;
    const range = (from: number, count: number, prefix: string) => Array.from({ length: count }, (_, i) => `${prefix}${from + i}`);
    this.joints = new Cells(this.$("joints-body") as HTMLTableSectionElement, range(1, n, "J"), 2);
    this.platforms = new Cells(this.$("platforms-body") as HTMLTableSectionElement, range(1, n, "P"), 6);
    this.sensors = new Cells(this.$("sensors-body") as HTMLTableSectionElement, range(0, n + 1, "P"), 4);
    // the platform table is long for a long robot: open by default only for a short one
    const details = this.$("platforms-body").closest("details");
    if (details) details.open = n <= 10;
    this.rowStates.length = 0;
    for (let i = 0; i <= n; i++) this.rowStates.push("ok");
  }

  setLink(state: LinkState, detail: string): void {
    this.link.textContent = detail ? `${state}: ${detail}` : state;
    this.link.className = `link ${state}`;
    document.body.dataset.link = state;
  }

  showMessage(text: string, isError = false): void {
    this.message.textContent = text;
    this.message.className = isError ? "message error" : "message";
  }

  badMessage(error: string): void {
    this.badMessages++;
    this.showMessage(`ignored ${this.badMessages} bad message(s); last: ${error}`, true);
  }

  private controls = "";

  setControls(paused: boolean, recording: boolean): void {
    const key = `${paused} ${recording}`;
    if (key === this.controls) return;
    this.controls = key;
    this.pauseButton.textContent = paused ? "Resume" : "Pause";
    this.pauseButton.classList.toggle("active", paused);
    this.recordButton.textContent = recording ? "Stop recording" : "Record";
    this.recordButton.classList.toggle("active", recording);
  }

  setRates(framesPerS: number, renderFps: number): void {
    this.rate.textContent = `${framesPerS.toFixed(0)} frames/s \u00b7 ${renderFps.toFixed(0)} fps`;
  }

  /** Show a frame (the newest one, about 10 times a second). Returns the sensor row states. */
  update(frame: Frame, paused: boolean): readonly RowState[] {
    const g = frame.g;
    const d = this.gPose.dataset;
    d.seq = String(frame.seq);
    d.paused = String(paused);
    d.tS = String(frame.t_s);
    d.runS = frame.run_s === null ? "" : String(frame.run_s);
    d.gXMm = String(g.xyz_mm[0]);
    d.gYMm = String(g.xyz_mm[1]);
    d.gZMm = String(g.xyz_mm[2]);
    d.gRollDeg = String(g.rpy_deg[0]);
    d.gPitchDeg = String(g.rpy_deg[1]);
    d.gYawDeg = String(g.rpy_deg[2]);
    for (let k = 0; k < 3; k++) {
      this.gText[k].textContent = fixed(g.xyz_mm[k], 2);
      this.gText[3 + k].textContent = fixed(g.rpy_deg[k], 2);
    }
    this.latency.textContent = frame.latency_ms === null ? "" : `latency ${fixed(frame.latency_ms, 2)} ms`;
    const flags = [];
    if (paused) flags.push("paused");
    if (frame.recording) flags.push("recording");
    if (frame.degraded) flags.push("degraded");
    // the time since the run started (an older server sends only t_s, the source's clock)
    const time = frame.run_s === null ? `t ${fixed(frame.t_s, 2)} s` : `run ${runTime(frame.run_s)}`;
    this.flags.textContent = `${time} \u00b7 seq ${frame.seq}${flags.length ? " \u00b7 " + flags.join(" \u00b7 ") : ""}`;
    this.flags.className = frame.degraded ? "flags degraded" : "flags";

    const joints = this.joints, platforms = this.platforms, sensors = this.sensors;
    if (joints === null || platforms === null || sensors === null) return this.rowStates;
    if (joints.shown())
      for (let j = 0; j < frame.joints_deg.length; j++) {
        joints.set(j, 0, fixed(frame.joints_deg[j][0], 2));
        joints.set(j, 1, fixed(frame.joints_deg[j][1], 2));
      }
    if (platforms.shown())
      for (let j = 0; j < frame.platforms.length; j++) {
        const p = frame.platforms[j];
        for (let k = 0; k < 3; k++) {
          platforms.set(j, k, fixed(p.xyz_mm[k], 1));
          platforms.set(j, 3 + k, fixed(p.rpy_deg[k], 1));
        }
      }
    const sensorsShown = sensors.shown();
    for (let i = 0; i < frame.sensors.length; i++) {
      const s = frame.sensors[i];
      if (sensorsShown) {
        sensors.set(i, 0, age(s.age_ms));
        sensors.set(i, 1, s.status);
        sensors.set(i, 2, i === 0 ? "" : fixed(s.twist_deg, 2));
        sensors.set(i, 3, fixed(s.heading_residual_deg, 2)); // the chain's; a dash with direct
      }
      const state = sensorRowState(s, TWIST_WARN_DEG); // the discs show it even when the table is closed
      if (this.rowStates[i] !== state) {
        this.rowStates[i] = state;
        sensors.rows[i].className = state === "ok" ? "" : `row-${state}`;
      }
    }
    const c = healthCounts(frame.sensors, TWIST_WARN_DEG, this.counts);
    const text = `sensors ${c.ok} ok` + (c.stale ? ` \u00b7 ${c.stale} stale` : "") + (c.missing ? ` \u00b7 ${c.missing} missing` : "") + (c.distrusted ? ` \u00b7 ${c.distrusted} distrusted` : "") + (c.twist ? ` \u00b7 ${c.twist} twisted` : "");
    this.health.textContent = text;
    this.health.className = c.missing || c.stale ? "health bad" : c.twist || c.distrusted ? "health warn" : "health";
    return this.rowStates;
  }
}
