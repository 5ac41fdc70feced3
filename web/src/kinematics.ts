// Points of the robot drawn from a frame's poses: U-joint centres and the backbone polyline.
// Module j (1..n) has its U-joint centre d1_j above P(j-1) along P(j-1)'s z axis, and Pj is
// d2_j above the centre along Pj's z (docs/conventions.md, "Forward kinematics"). P0 is the
// origin with identity orientation: the frame's poses are in P0.

import type { FramePose } from "./protocol";
import { zAxisFromRpyDeg } from "./pose";

const zAxis = new Float64Array(3); // scratch (single-threaded; never escapes)

/**
 * Joint centres of modules 1..n into out[3*(j-1) ..] (mm, P0 frame).
 * platforms: poses of P1..Pn; d1_mm: per module. Only P0..P(n-1) are needed.
 */
export function jointCentres(out: Float64Array | Float32Array, platforms: readonly FramePose[], d1_mm: readonly number[]): void {
  const n = d1_mm.length;
  // module 1: P0 is the identity at the origin
  out[0] = 0; out[1] = 0; out[2] = d1_mm[0];
  for (let j = 1; j < n; j++) {
    const lower = platforms[j - 1]; // P_j in 1-based naming, the lower platform of module j+1
    zAxisFromRpyDeg(zAxis, lower.rpy_deg);
    const d = d1_mm[j], o = 3 * j;
    out[o] = lower.xyz_mm[0] + d * zAxis[0];
    out[o + 1] = lower.xyz_mm[1] + d * zAxis[1];
    out[o + 2] = lower.xyz_mm[2] + d * zAxis[2];
  }
}

/** Points on the backbone polyline: P0, J1, P1, J2, ..., Jn, Pn, G (2n + 2 points). */
export function backbonePointCount(modules: number): number {
  return 2 * modules + 2;
}

/** The backbone polyline into out (3 floats per point), from the poses and the joint centres. */
export function backbonePoints(out: Float32Array | Float64Array, platforms: readonly FramePose[], g: FramePose, centres: ArrayLike<number>): void {
  const n = platforms.length;
  out[0] = 0; out[1] = 0; out[2] = 0;
  for (let j = 0; j < n; j++) {
    const c = 3 * j, o = 6 * j + 3, p = platforms[j].xyz_mm;
    out[o] = centres[c]; out[o + 1] = centres[c + 1]; out[o + 2] = centres[c + 2];
    out[o + 3] = p[0]; out[o + 4] = p[1]; out[o + 5] = p[2];
  }
  const o = 6 * n + 3;
  out[o] = g.xyz_mm[0]; out[o + 1] = g.xyz_mm[1]; out[o + 2] = g.xyz_mm[2];
}

/** Length of the straight robot from P0 to G (mm): sum of d1 + d2 plus the tool's offset. */
export function straightLengthMm(d1_mm: readonly number[], d2_mm: readonly number[], tool_xyz_mm: ArrayLike<number>): number {
  let s = 0;
  for (let j = 0; j < d1_mm.length; j++) s += d1_mm[j] + d2_mm[j];
  return s + Math.hypot(tool_xyz_mm[0], tool_xyz_mm[1], tool_xyz_mm[2]);
}
