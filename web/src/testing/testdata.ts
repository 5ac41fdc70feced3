// Test-only readers of the repository's language-neutral test vectors (testdata/README.md).

import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";

export const TESTDATA = fileURLToPath(new URL("../../../testdata/", import.meta.url));

/** A CSV file as rows of {column: number} (empty cells are NaN). */
export function readCsv(path: string): { header: string[]; rows: Record<string, number>[]; text: Record<string, string>[] } {
  const lines = readFileSync(path, "utf8").split(/\r?\n/).filter((l) => l.trim() !== "");
  const header = lines[0].split(",");
  const text = lines.slice(1).map((l) => Object.fromEntries(l.split(",").map((v, i) => [header[i], v])));
  const rows = text.map((r) => Object.fromEntries(Object.entries(r).map(([k, v]) => [k, v === "" ? NaN : Number(v)])));
  return { header, rows, text };
}

export interface CaseRobot {
  modules: number;
  d1_mm: number[];
  d2_mm: number[];
  tool_xyz_mm: [number, number, number];
  tool_rpy_deg: [number, number, number];
}

/**
 * The subset of the robot TOML that testdata/generate.py writes: top-level numbers, [tool]
 * arrays, and [[module]] tables overriding d1_mm/d2_mm of modules 1, 2, ... in order.
 */
export function readCaseRobot(path: string): CaseRobot {
  const top: Record<string, string> = {};
  const tool: Record<string, string> = {};
  const modules: Record<string, string>[] = [];
  let section: Record<string, string> = top;
  for (const raw of readFileSync(path, "utf8").split(/\r?\n/)) {
    const line = raw.replace(/#.*$/, "").trim();
    if (line === "") continue;
    if (line === "[tool]") section = tool;
    else if (line === "[[module]]") modules.push((section = {}));
    else {
      const m = /^(\w+)\s*=\s*(.+)$/.exec(line);
      if (m === null) throw new Error(`${path}: cannot read ${JSON.stringify(raw)}`);
      section[m[1]] = m[2];
    }
  }
  const vec = (s: string | undefined): [number, number, number] => {
    if (s === undefined) return [0, 0, 0];
    const v = JSON.parse(s) as number[];
    return [v[0], v[1], v[2]];
  };
  const n = Number(top.modules);
  const d1 = Array.from({ length: n }, (_, j) => Number(modules[j]?.d1_mm ?? top.d1_mm));
  const d2 = Array.from({ length: n }, (_, j) => Number(modules[j]?.d2_mm ?? top.d2_mm));
  return { modules: n, d1_mm: d1, d2_mm: d2, tool_xyz_mm: vec(tool.xyz_mm), tool_rpy_deg: vec(tool.rpy_deg) };
}

export const CASES = ["n1", "n4_yx", "n4_twist", "n10_xy", "n20_yx", "n50_yx", "yaw_wrap", "gimbal"];

/** A small seeded generator (reproducible test inputs), uniform in [0, 1). */
export function mulberry32(seed: number): () => number {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}
