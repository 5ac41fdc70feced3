import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { BinaryFrameDecoder, BinaryLayout } from "./binary";
import { parseFrame, type Frame } from "./protocol";
import { TESTDATA } from "./testing/testdata";

// testdata/frames/NAME.bin and NAME.json: the same frame from the server's binary and JSON encoders
// (src/snakesense/io/framebin.py, framejson.py; written and checked by tests/test_framebin.py).
function vector(name: string): { buffer: ArrayBuffer; json: Frame; modules: number } {
  const bytes = readFileSync(`${TESTDATA}frames/${name}.bin`);
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength) as ArrayBuffer;
  const doc = JSON.parse(readFileSync(`${TESTDATA}frames/${name}.json`, "utf8"));
  const modules = (doc.joints_deg as unknown[]).length;
  return { buffer, json: parseFrame(doc, modules), modules };
}

function close(a: number | null | undefined, b: number | null | undefined, where: string): void {
  if (a === null || b === null || a === undefined || b === undefined || Number.isNaN(a) || Number.isNaN(b)) {
    expect(a === null || a === undefined || Number.isNaN(a), where).toBe(b === null || b === undefined || Number.isNaN(b));
    return;
  }
  expect(Math.abs(a - b), `${where}: ${a} vs ${b}`).toBeLessThanOrEqual(1e-6); // the JSON's 6 decimals
}

function expectSameFrame(bin: Frame, json: Frame): void {
  close(bin.t_s, json.t_s, "t_s");
  close(bin.run_s, json.run_s, "run_s");
  close(bin.latency_ms, json.latency_ms, "latency_ms");
  expect(bin.seq).toBe(json.seq);
  expect([bin.degraded, bin.paused, bin.recording]).toEqual([json.degraded, json.paused, json.recording]);
  expect(bin.joints_deg.length).toBe(json.joints_deg.length);
  json.joints_deg.forEach((j, k) => [0, 1].forEach((i) => close(bin.joints_deg[k][i], j[i], `joints_deg[${k}][${i}]`)));
  const poses = (f: Frame) => [...f.platforms, f.g];
  poses(json).forEach((p, k) =>
    [0, 1, 2].forEach((i) => {
      close(poses(bin)[k].xyz_mm[i], p.xyz_mm[i], `pose ${k} xyz_mm[${i}]`);
      close(poses(bin)[k].rpy_deg[i], p.rpy_deg[i], `pose ${k} rpy_deg[${i}]`);
    }),
  );
  json.sensors.forEach((s, i) => {
    const b = bin.sensors[i];
    expect([b.platform, b.status, b.distrusted]).toEqual([s.platform, s.status, s.distrusted]);
    close(b.age_ms, s.age_ms, `sensors[${i}].age_ms`);
    close(b.twist_deg, s.twist_deg, `sensors[${i}].twist_deg`);
    close(b.heading_residual_deg, s.heading_residual_deg, `sensors[${i}].heading_residual_deg`);
    expect(b.age_ms === null).toBe(s.age_ms === null); // null, not NaN, like the JSON's
  });
  if (json.chain === undefined) expect(bin.chain).toBeUndefined();
  else expect({ ...bin.chain, unobservable: [...bin.chain!.unobservable] }).toEqual(json.chain);
  expect(bin.calibration).toEqual(json.calibration);
}

describe("binary frames (docs/api.md) against the server's encoders", () => {
  for (const name of ["n3-missing", "n3-chain-stale", "n50"]) {
    it(`decodes testdata/frames/${name}.bin to its JSON document`, () => {
      const { buffer, json, modules } = vector(name);
      expect(buffer.byteLength).toBeGreaterThanOrEqual(new BinaryLayout(modules, json.chain !== undefined).size);
      expectSameFrame(new BinaryFrameDecoder(modules).decode(buffer), json);
    });
  }

  it("the vectors cover what they are for: a missing sensor, a stale one, the chain, a calibration, paused", () => {
    const missing = vector("n3-missing").json, chain = vector("n3-chain-stale").json;
    expect(missing.sensors.map((s) => s.status)).toEqual(["ok", "ok", "missing", "ok"]);
    expect(Number.isNaN(missing.g.xyz_mm[0])).toBe(true);
    expect(chain.sensors[3].status).toBe("stale");
    expect(chain.chain?.unobservable).toEqual([2]);
    expect([chain.paused, chain.recording, chain.calibration?.state]).toEqual([true, true, "collecting"]);
  });

  it("rewrites one Frame in place: the same objects and views for every message", () => {
    const a = vector("n3-missing"), b = vector("n3-chain-stale");
    const decoder = new BinaryFrameDecoder(3);
    const first = decoder.decode(a.buffer);
    const views = [first.g.xyz_mm, first.platforms[1].rpy_deg, first.joints_deg[2], first.sensors[3]];
    const second = decoder.decode(b.buffer);
    expect(second).toBe(first);
    expect([second.g.xyz_mm, second.platforms[1].rpy_deg, second.joints_deg[2], second.sensors[3]]).toEqual(views);
    views.forEach((v, i) => expect([second.g.xyz_mm, second.platforms[1].rpy_deg, second.joints_deg[2], second.sensors[3]][i]).toBe(v));
    expectSameFrame(second, b.json);
    expectSameFrame(decoder.decode(a.buffer), a.json); // and back: no chain, no calibration
  });

  it("refuses what is not a binary frame of this robot, naming why", () => {
    const { buffer } = vector("n3-missing");
    const decoder = new BinaryFrameDecoder(3);
    const edit = (f: (u: Uint8Array) => void, size = buffer.byteLength) => {
      const copy = buffer.slice(0, size);
      f(new Uint8Array(copy));
      return copy;
    };
    expect(() => decoder.decode(buffer.slice(0, 39))).toThrow(/at least 40 bytes/);
    expect(() => decoder.decode(edit((u) => (u[0] = 0x58)))).toThrow(/magic/);
    expect(() => decoder.decode(edit((u) => (u[4] = 2)))).toThrow(/version 2/);
    expect(() => new BinaryFrameDecoder(4).decode(buffer)).toThrow(/3 modules for a robot of 4/);
    expect(() => decoder.decode(buffer.slice(0, buffer.byteLength - 1))).toThrow(/expected 340 bytes/);
    expect(() => decoder.decode(edit((u) => (u[u.length - 1] = 9)))).toThrow(/sensors\[3\]\.status/);
    expect(() => decoder.decode(edit((u) => new DataView(u.buffer).setFloat64(40, Infinity, true)))).toThrow(/infinite/);
    expect(() => decoder.decode(edit((u) => (u[5] |= 16)))).toThrow(/calibration/);
  });
});
