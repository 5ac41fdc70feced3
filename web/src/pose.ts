// Poses -> matrices, in the convention of docs/conventions.md: R = Rz(yaw) Ry(pitch) Rx(roll),
// rpy_deg = [roll, pitch, yaw], columns of R are the body's axes written in P0.
// Everything writes into caller-owned arrays: nothing is allocated per call.

export type Vec3Like = ArrayLike<number>;
export type Out = { [i: number]: number; readonly length: number };

const DEG = Math.PI / 180;

/** R (row-major, out[3*row + col]) of ZYX Euler angles in degrees. */
export function rotationFromRpyDeg(out: Out, rpy_deg: Vec3Like): Out {
  const r = rpy_deg[0] * DEG, p = rpy_deg[1] * DEG, y = rpy_deg[2] * DEG;
  const cr = Math.cos(r), sr = Math.sin(r), cp = Math.cos(p), sp = Math.sin(p), cy = Math.cos(y), sy = Math.sin(y);
  out[0] = cy * cp; out[1] = cy * sp * sr - sy * cr; out[2] = cy * sp * cr + sy * sr;
  out[3] = sy * cp; out[4] = sy * sp * sr + cy * cr; out[5] = sy * sp * cr - cy * sr;
  out[6] = -sp;     out[7] = cp * sr;                out[8] = cp * cr;
  return out;
}

/**
 * The 4x4 homogeneous transform p0_T_body of a pose, column-major as three.js's
 * Matrix4.elements (out[4*col + row]), with the body's axes scaled by `scale`
 * (1: a rigid transform; the scale only affects the rotation part).
 */
export function matrix4FromPose(out: Out, xyz_mm: Vec3Like, rpy_deg: Vec3Like, scale = 1): Out {
  const r = rpy_deg[0] * DEG, p = rpy_deg[1] * DEG, y = rpy_deg[2] * DEG;
  const cr = Math.cos(r), sr = Math.sin(r), cp = Math.cos(p), sp = Math.sin(p), cy = Math.cos(y), sy = Math.sin(y);
  // column 0: the body's x axis
  out[0] = cy * cp * scale; out[1] = sy * cp * scale; out[2] = -sp * scale; out[3] = 0;
  // column 1: y axis
  out[4] = (cy * sp * sr - sy * cr) * scale; out[5] = (sy * sp * sr + cy * cr) * scale; out[6] = cp * sr * scale; out[7] = 0;
  // column 2: z axis
  out[8] = (cy * sp * cr + sy * sr) * scale; out[9] = (sy * sp * cr - cy * sr) * scale; out[10] = cp * cr * scale; out[11] = 0;
  // column 3: origin
  out[12] = xyz_mm[0]; out[13] = xyz_mm[1]; out[14] = xyz_mm[2]; out[15] = 1;
  return out;
}

/** The body's z axis in P0 (third column of R) for ZYX Euler angles in degrees, into out[at..at+2]. */
export function zAxisFromRpyDeg(out: Out, rpy_deg: Vec3Like, at = 0): Out {
  const r = rpy_deg[0] * DEG, p = rpy_deg[1] * DEG, y = rpy_deg[2] * DEG;
  const cr = Math.cos(r), sr = Math.sin(r), cp = Math.cos(p), sp = Math.sin(p), cy = Math.cos(y), sy = Math.sin(y);
  out[at] = cy * sp * cr + sy * sr;
  out[at + 1] = sy * sp * cr - cy * sr;
  out[at + 2] = cp * cr;
  return out;
}
