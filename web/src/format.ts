// Text and highlighting of the panels: fixed decimals, the sensor health rows.

import type { SensorHealth } from "./protocol";

export const DASH = "\u2013"; // shown for a value that is not there

/** x with `decimals` decimals; never "-0.00" (a tiny negative rounds to 0); DASH for null/NaN. */
export function fixed(x: number | null | undefined, decimals: number): string {
  if (x === null || x === undefined || !Number.isFinite(x)) return DASH;
  const s = x.toFixed(decimals);
  return /^-0\.?0*$/.test(s) ? s.slice(1) : s;
}

/** A sensor's age: "12", "1.2 s", "3 min"; DASH when never heard from. */
export function age(ms: number | null): string {
  if (ms === null || !Number.isFinite(ms)) return DASH;
  if (ms < 1000) return Math.round(ms).toString();
  if (ms < 60_000) return `${(ms / 1000).toFixed(1)} s`;
  return `${Math.round(ms / 60_000)} min`;
}

/** Time since the run started: "12.3 s", then "14:04", then "1:02:03"; DASH when unknown. */
export function runTime(s: number | null | undefined): string {
  if (s === null || s === undefined || !Number.isFinite(s) || s < 0) return DASH;
  if (s < 60) return `${s.toFixed(1)} s`;
  const whole = Math.floor(s), sec = whole % 60, min = Math.floor(whole / 60) % 60, h = Math.floor(whole / 3600);
  const ss = String(sec).padStart(2, "0");
  return h > 0 ? `${h}:${String(min).padStart(2, "0")}:${ss}` : `${min}:${ss}`;
}

export type RowState = "ok" | "stale" | "missing" | "distrusted" | "twist";

/**
 * The highlight of a sensor row: missing and stale (from the server) first; then, with the
 * chain estimator (the sensor has a heading residual), whether it distrusts the sensor's
 * heading; without it, a twist residual beyond twistWarnDeg (the sign of magnetic disturbance
 * or a loose sensor: a twist is the joint's, of two sensors, where the chain names the one).
 */
export function sensorRowState(s: SensorHealth, twistWarnDeg: number): RowState {
  if (s.status !== "ok") return s.status;
  if (s.distrusted) return "distrusted";
  if (s.heading_residual_deg !== null && s.heading_residual_deg !== undefined) return "ok";
  return s.twist_deg !== null && Math.abs(s.twist_deg) > twistWarnDeg ? "twist" : "ok";
}

export interface HealthCounts {
  ok: number;
  stale: number;
  missing: number;
  distrusted: number;
  twist: number;
}

/** How many sensors are in each state (for the status line). Fills and returns `out`. */
export function healthCounts(sensors: readonly SensorHealth[], twistWarnDeg: number, out: HealthCounts): HealthCounts {
  out.ok = out.stale = out.missing = out.distrusted = out.twist = 0;
  for (const s of sensors) out[sensorRowState(s, twistWarnDeg)]++;
  return out;
}

/** "P3, P7" of the sensors not ok, or "" when all are. */
export function namesNotOk(sensors: readonly SensorHealth[]): string {
  return sensors.filter((s) => s.status !== "ok").map((s) => `P${s.platform}`).join(", ");
}

/** A live calibration's progress as one line for the message area. */
export function calibrationProgressText(c: { done_s: number; total_s: number }): string {
  return `calibrate: hold the robot still in the reference pose: ${c.done_s.toFixed(1)} of ${c.total_s} s`;
}

/** The reply of the calibrate command: the twist of each joint before and after, and the file. */
export function calibrateText(reply: { ok: boolean; error?: unknown; [k: string]: unknown }): string {
  if (!reply.ok) return replyText("calibrate", reply);
  const list = (v: unknown) => (Array.isArray(v) ? v.map((x) => fixed(typeof x === "number" ? x : null, 2)).join(" ") : DASH);
  return `calibrate: applied; twist per joint before ${list(reply.twist_before_deg)} deg, after ${list(reply.twist_after_deg)} deg; wrote ${String(reply.file)}`;
}

/** The reply of a control command as one line for the message area. */
export function replyText(cmd: string, reply: { ok: boolean; error?: unknown; [k: string]: unknown }): string {
  if (!reply.ok) return `${cmd}: ${typeof reply.error === "string" ? reply.error : "refused"}`;
  const extra = Object.entries(reply)
    .filter(([k]) => k !== "reply" && k !== "ok")
    .map(([k, v]) => `${k} ${typeof v === "string" ? v : JSON.stringify(v)}`)
    .join(", ");
  return extra ? `${cmd}: ok (${extra})` : `${cmd}: ok`;
}
