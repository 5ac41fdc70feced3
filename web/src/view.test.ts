import * as THREE from "three";
import { describe, expect, it } from "vitest";
import { fitDistance, reachRadiusMm } from "./view";
import { CASES, readCaseRobot, readCsv, TESTDATA } from "./testing/testdata";

describe("reachRadiusMm: no shape takes a body or G farther from P0", () => {
  for (const name of CASES) {
    it(name, () => {
      const c = readCaseRobot(`${TESTDATA}cases/${name}/robot.toml`);
      const reach = reachRadiusMm({ d1_mm: c.d1_mm, d2_mm: c.d2_mm, tool: { xyz_mm: c.tool_xyz_mm, rpy_deg: c.tool_rpy_deg } });
      const { rows } = readCsv(`${TESTDATA}cases/${name}/shape.csv`);
      let farthest = 0;
      for (const row of rows)
        for (const body of [...Array.from({ length: c.modules }, (_, j) => `p${j + 1}`), "g"])
          farthest = Math.max(farthest, Math.hypot(row[`${body}_x_mm`], row[`${body}_y_mm`], row[`${body}_z_mm`]));
      expect(farthest).toBeLessThanOrEqual(reach + 1e-6);
      expect(farthest).toBeGreaterThan(0.3 * reach); // the cases do move the robot about
    });
  }
});

describe("fitDistance", () => {
  // points all over a sphere of radius r about the origin, seen from `distance` along `dir`
  function extent(r: number, aspect: number, distance: number, dir: THREE.Vector3): number {
    const camera = new THREE.PerspectiveCamera(40, aspect, 0.1, 1e6);
    camera.position.copy(dir).normalize().multiplyScalar(distance);
    camera.lookAt(0, 0, 0);
    camera.updateMatrixWorld();
    let worst = 0;
    const v = new THREE.Vector3();
    for (let i = 0; i < 2000; i++) {
      const z = 1 - (2 * (i + 0.5)) / 2000, phi = i * 2.399963229728653; // a Fibonacci sphere
      const s = Math.sqrt(1 - z * z);
      v.set(r * s * Math.cos(phi), r * s * Math.sin(phi), r * z).project(camera);
      worst = Math.max(worst, Math.abs(v.x), Math.abs(v.y));
    }
    return worst;
  }

  for (const aspect of [0.45, 1, 1.6, 3]) {
    it(`keeps the whole sphere in a view of aspect ${aspect}, with the margin to spare`, () => {
      const d = fitDistance(200, 40, aspect, 1.05);
      const e = extent(200, aspect, d, new THREE.Vector3(1, 1.1, 1.7));
      expect(e).toBeLessThan(1);
      expect(e).toBeGreaterThan(0.9); // and not much farther than needed
      expect(extent(200, aspect, fitDistance(200, 40, aspect, 1), new THREE.Vector3(0.3, -1, 0.2))).toBeCloseTo(1, 2);
    });
  }
});
