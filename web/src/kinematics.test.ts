import { describe, expect, it } from "vitest";
import { backbonePointCount, backbonePoints, jointCentres, straightLengthMm } from "./kinematics";
import { rotationFromRpyDeg, zAxisFromRpyDeg } from "./pose";
import type { Pose } from "./protocol";
import { CASES, readCaseRobot, readCsv, TESTDATA } from "./testing/testdata";

function posesOfRow(row: Record<string, number>, n: number): { platforms: Pose[]; g: Pose } {
  const pose = (p: string): Pose => ({
    xyz_mm: [row[`${p}_x_mm`], row[`${p}_y_mm`], row[`${p}_z_mm`]],
    rpy_deg: [row[`${p}_roll_deg`], row[`${p}_pitch_deg`], row[`${p}_yaw_deg`]],
  });
  return { platforms: Array.from({ length: n }, (_, j) => pose(`p${j + 1}`)), g: pose("g") };
}

describe("jointCentres on the testdata cases (expected shapes written by the numpy reference)", () => {
  for (const name of CASES) {
    it(`${name}: the centre d1 above P(j-1) is also d2 below Pj along Pj's z, and G is the tool offset from Pn`, () => {
      const robot = readCaseRobot(`${TESTDATA}cases/${name}/robot.toml`);
      const { rows } = readCsv(`${TESTDATA}cases/${name}/shape.csv`);
      const n = robot.modules;
      const centres = new Float64Array(3 * n), z = new Float64Array(3), r = new Float64Array(9);
      expect(rows.length).toBeGreaterThan(10);
      for (const row of rows) {
        const { platforms, g } = posesOfRow(row, n);
        jointCentres(centres, platforms, robot.d1_mm);
        for (let j = 0; j < n; j++) {
          zAxisFromRpyDeg(z, platforms[j].rpy_deg);
          for (let k = 0; k < 3; k++) {
            const fromAbove = platforms[j].xyz_mm[k] - robot.d2_mm[j] * z[k];
            expect(Math.abs(centres[3 * j + k] - fromAbove), `t ${row.t_s} joint ${j + 1} axis ${k}`).toBeLessThan(1e-6);
          }
        }
        rotationFromRpyDeg(r, platforms[n - 1].rpy_deg);
        const t = robot.tool_xyz_mm, pn = platforms[n - 1].xyz_mm;
        for (let k = 0; k < 3; k++) {
          const gk = pn[k] + r[3 * k] * t[0] + r[3 * k + 1] * t[1] + r[3 * k + 2] * t[2];
          expect(Math.abs(g.xyz_mm[k] - gk)).toBeLessThan(1e-6);
        }
      }
    });
  }

  it("puts the first joint centre d1 above P0 (the origin) whatever the frame says", () => {
    const c = new Float64Array(3);
    jointCentres(c, [{ xyz_mm: [5, 6, 7], rpy_deg: [10, 20, 30] }], [12.5]);
    expect(Array.from(c)).toEqual([0, 0, 12.5]);
  });

  it("gives NaN centres above a platform whose pose is unknown", () => {
    const c = new Float64Array(6);
    jointCentres(c, [{ xyz_mm: [NaN, NaN, NaN], rpy_deg: [NaN, NaN, NaN] }, { xyz_mm: [NaN, NaN, NaN], rpy_deg: [NaN, NaN, NaN] }], [10, 10]);
    expect(c[2]).toBe(10);
    expect(Number.isNaN(c[3]) && Number.isNaN(c[5])).toBe(true);
  });
});

describe("backbonePoints", () => {
  it("runs P0, J1, P1, J2, P2, G", () => {
    const platforms: Pose[] = [
      { xyz_mm: [0, 0, 50], rpy_deg: [0, 0, 0] },
      { xyz_mm: [1, 2, 100], rpy_deg: [0, 0, 0] },
    ];
    const g: Pose = { xyz_mm: [1, 2, 140], rpy_deg: [0, 0, 0] };
    const centres = new Float64Array([0, 0, 25, 0.5, 1, 75]);
    expect(backbonePointCount(2)).toBe(6);
    const out = new Float32Array(18);
    backbonePoints(out, platforms, g, centres);
    expect(Array.from(out)).toEqual([0, 0, 0, 0, 0, 25, 0, 0, 50, 0.5, 1, 75, 1, 2, 100, 1, 2, 140]);
  });

  it("straightLengthMm adds the modules and the tool offset", () => {
    expect(straightLengthMm([25, 25], [25, 30], [0, 3, 4])).toBe(110);
  });
});
