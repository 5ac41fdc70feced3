import { describe, expect, it } from "vitest";
import * as THREE from "three";
import { matrix4FromPose, rotationFromRpyDeg, zAxisFromRpyDeg } from "./pose";
import { mulberry32, readCsv, TESTDATA } from "./testing/testdata";

describe("rotationFromRpyDeg", () => {
  const euler = readCsv(`${TESTDATA}math_vectors.csv`).text.filter((r) => r.kind === "euler_to_matrix");

  it("matches every euler_to_matrix vector of testdata/math_vectors.csv (Rz(yaw) Ry(pitch) Rx(roll))", () => {
    expect(euler.length).toBeGreaterThan(20);
    const out = new Float64Array(9);
    for (const row of euler) {
      rotationFromRpyDeg(out, [Number(row.in0), Number(row.in1), Number(row.in2)]);
      for (let k = 0; k < 9; k++) expect(Math.abs(out[k] - Number(row[`out${k}`])), `${row.in0},${row.in1},${row.in2} [${k}]`).toBeLessThan(1e-12);
    }
  });

  it("is roll about x, then pitch about y, then yaw about z (a 90 deg yaw takes x to y)", () => {
    const r = rotationFromRpyDeg(new Float64Array(9), [0, 0, 90]);
    // column 0 = the body's x axis in P0
    expect([r[0], r[3], r[6]].map((v) => Math.round(v * 1e12) / 1e12 + 0)).toEqual([0, 1, 0]);
    const p = rotationFromRpyDeg(new Float64Array(9), [0, 90, 0]);
    // a 90 deg pitch takes the body's z axis to P0's +x
    expect([p[2], p[5], p[8]].map((v) => Math.round(v * 1e12) / 1e12 + 0)).toEqual([1, 0, 0]);
  });
});

describe("matrix4FromPose", () => {
  const rng = mulberry32(7);
  const poses = Array.from({ length: 200 }, () => ({
    xyz: [rng() * 400 - 200, rng() * 400 - 200, rng() * 400 - 200],
    rpy: [rng() * 360 - 180, rng() * 180 - 90, rng() * 360 - 180],
  }));

  it("equals three.js's compose() of the ZYX Euler (so the viewer feeds three the convention's matrices)", () => {
    const out = new Float64Array(16);
    const expected = new THREE.Matrix4();
    const q = new THREE.Quaternion();
    const d = THREE.MathUtils.degToRad;
    for (const { xyz, rpy } of poses) {
      matrix4FromPose(out, xyz, rpy);
      // three's Euler order "ZYX" is the matrix Rz * Ry * Rx
      q.setFromEuler(new THREE.Euler(d(rpy[0]), d(rpy[1]), d(rpy[2]), "ZYX"));
      expected.compose(new THREE.Vector3(xyz[0], xyz[1], xyz[2]), q, new THREE.Vector3(1, 1, 1));
      for (let k = 0; k < 16; k++) expect(out[k]).toBeCloseTo(expected.elements[k], 9);
    }
  });

  it("is the rotation of rotationFromRpyDeg in column-major order, the origin in column 3, scaled axes", () => {
    const m = new Float64Array(16), r = new Float64Array(9), z = new Float64Array(3);
    for (const { xyz, rpy } of poses) {
      matrix4FromPose(m, xyz, rpy, 2.5);
      rotationFromRpyDeg(r, rpy);
      for (let row = 0; row < 3; row++) for (let col = 0; col < 3; col++) expect(m[4 * col + row]).toBeCloseTo(2.5 * r[3 * row + col], 12);
      expect([m[12], m[13], m[14], m[15]]).toEqual([xyz[0], xyz[1], xyz[2], 1]);
      expect([m[3], m[7], m[11]]).toEqual([0, 0, 0]);
      zAxisFromRpyDeg(z, rpy);
      for (let k = 0; k < 3; k++) expect(z[k]).toBeCloseTo(r[3 * k + 2], 14);
    }
  });
});
