import { describe, expect, it } from "vitest";
import { checkFrame, frameIsValid, parseFrame, parseMessage, parseRobot, parseRobots, ProtocolError, sameGeometry } from "./protocol";
import { chainFrameJson, frameJson, ROBOT } from "./testing/fixtures";

const copy = <T>(x: T): T => JSON.parse(JSON.stringify(x)) as T;

function errorOf(f: () => unknown): string {
  try {
    f();
  } catch (e) {
    expect(e).toBeInstanceOf(ProtocolError);
    return (e as Error).message;
  }
  throw new Error("did not throw");
}

describe("parseRobots", () => {
  const doc = {
    api_version: 1,
    robots: [
      { name: "alpha", key: "snakesense/alpha", alive_s: 12.5, status: null },
      { name: "beta", key: "snakesense/beta", alive_s: 0.25, status: { state: "running" } },
    ],
    showing: "alpha",
    switchable: true,
  };

  it("reads the /api/robots document", () => {
    expect(parseRobots(copy(doc))).toEqual({
      robots: [
        { name: "alpha", alive_s: 12.5 },
        { name: "beta", alive_s: 0.25 },
      ],
      showing: "alpha",
      switchable: true,
    });
    const older = copy(doc) as Record<string, unknown>; // a server without the picker's fields: nothing to switch
    delete older.showing;
    delete older.switchable;
    expect(parseRobots(older)).toMatchObject({ showing: null, switchable: false });
  });

  it("names the field at fault", () => {
    expect(errorOf(() => parseRobots({ ...copy(doc), robots: [{ name: 3, alive_s: 1 }] }))).toContain("robots[0].name");
    expect(errorOf(() => parseRobots({ ...copy(doc), api_version: 2 }))).toContain("api_version");
  });
});

describe("parseRobot", () => {
  it("reads the /api/robot document", () => {
    const r = parseRobot(copy(ROBOT));
    expect(r.modules).toBe(2);
    expect(r.d2_mm).toEqual([25, 30]);
    expect(r.joint_order).toBe("yx");
    expect(r.tool.xyz_mm).toEqual([0, 0, 40]);
    expect(r.sensors[2]).toEqual({ platform: 2, node: null, port: "/dev/ttyUSB2", can_id: null, rpy_deg: [0, 0, 180] });
    expect(r.rate_hz).toBe(100);
  });

  it("names the field at fault", () => {
    const without = copy(ROBOT) as Record<string, unknown>;
    delete without.modules;
    expect(errorOf(() => parseRobot(without))).toBe("modules: missing");
    expect(errorOf(() => parseRobot({ ...copy(ROBOT), d1_mm: [25] }))).toBe("d1_mm: expected 2 items, got 1");
    expect(errorOf(() => parseRobot({ ...copy(ROBOT), d2_mm: [25, -1] }))).toBe("d2_mm[1]: expected a length >= 0 mm, got -1");
    expect(errorOf(() => parseRobot({ ...copy(ROBOT), joint_order: "zz" }))).toBe('joint_order: expected "yx" or "xy", got "zz"');
    expect(errorOf(() => parseRobot({ ...copy(ROBOT), tool: { xyz_mm: [0, 0], rpy_deg: [0, 0, 0] } }))).toBe("tool.xyz_mm: expected 3 items, got 2");
    expect(errorOf(() => parseRobot({ ...copy(ROBOT), api_version: 2 }))).toBe("api_version: this viewer speaks version 1, the server 2");
    expect(errorOf(() => parseRobot([]))).toBe("robot: expected an object, got an array of 0");
  });
});

describe("parseFrame", () => {
  it("accepts a frame of the robot's size and keeps its values", () => {
    const f = parseFrame(frameJson(), 2);
    expect(f.seq).toBe(7);
    expect(f.g.xyz_mm).toEqual([1.25, -2.5, 144.75]);
    expect(f.sensors[1].status).toBe("stale");
    expect(f.degraded).toBe(true);
  });

  it("turns the server's null (NaN: above a missing sensor) into NaN, keeps null ages and twists", () => {
    const j = frameJson();
    (j.g as { xyz_mm: unknown[] }).xyz_mm = [null, null, null];
    (j.joints_deg as unknown[][])[1] = [null, null];
    (j.sensors as Record<string, unknown>[])[2] = { platform: 2, age_ms: null, status: "missing", twist_deg: null };
    const f = parseFrame(j, 2);
    expect(Array.from(f.g.xyz_mm).every(Number.isNaN)).toBe(true);
    expect(Array.from(f.joints_deg[1]).every(Number.isNaN)).toBe(true);
    expect(f.sensors[2].age_ms).toBeNull();
  });

  it("fills the optional flags, latency and run time when absent", () => {
    const j = frameJson();
    delete j.paused;
    delete j.recording;
    delete j.latency_ms;
    delete j.run_s; // a server from before run_s
    const f = parseFrame(j, 2);
    expect([f.paused, f.recording, f.latency_ms, f.run_s]).toEqual([false, false, null, null]);
    expect(checkFrame(frameJson(), 2).run_s).toBe(1.23);
    expect(parseFrame(frameJson(), 2).run_s).toBe(1.23);
    expect(errorOf(() => parseFrame({ ...frameJson(), run_s: "1" }, 2))).toBe('run_s: expected a finite number, got "1"');
  });

  it("reads the chain estimator's fields, and fills them for a frame without", () => {
    const f = parseFrame(chainFrameJson(), 2);
    expect(f.sensors.map((s) => [s.heading_residual_deg, s.distrusted])).toEqual([[0.4, false], [null, false], [12.5, true]]);
    expect(f.chain).toEqual({ iterations: 4, converged: true, cost: 3.25, at_limit: 0, unobservable: [2] });
    const d = parseFrame(frameJson(), 2);
    expect(d.chain).toBeUndefined();
    expect(d.sensors.every((s) => s.heading_residual_deg === null && s.distrusted === false)).toBe(true);
    const bad = chainFrameJson();
    (bad.chain as Record<string, unknown>).unobservable = [0];
    expect(errorOf(() => parseFrame(bad, 2))).toBe("chain.unobservable[0]: expected an integer >= 1, got 0");
    const flag = chainFrameJson();
    (flag.sensors as Record<string, unknown>[])[1].distrusted = "yes";
    expect(errorOf(() => parseFrame(flag, 2))).toBe('sensors[1].distrusted: expected true or false, got "yes"');
  });

  it("refuses frames of another size or with wrong types, naming the field", () => {
    expect(errorOf(() => parseFrame(frameJson(), 3))).toBe("joints_deg: expected 3 items, got 2");
    const j = frameJson();
    (j.sensors as unknown[]).pop();
    expect(errorOf(() => parseFrame(j, 2))).toBe("sensors: expected 3 items, got 2");
    expect(errorOf(() => parseFrame({ ...frameJson(), seq: -1 }, 2))).toBe("seq: expected an integer >= 0, got -1");
    expect(errorOf(() => parseFrame({ ...frameJson(), t_s: "1" }, 2))).toBe('t_s: expected a finite number, got "1"');
    const bad = frameJson();
    (bad.platforms as { rpy_deg: unknown[] }[])[1].rpy_deg[2] = "6";
    expect(errorOf(() => parseFrame(bad, 2))).toBe('platforms[1].rpy_deg[2]: expected a finite number, got "6"');
    const status = frameJson();
    (status.sensors as Record<string, unknown>[])[1].status = "dead";
    expect(errorOf(() => parseFrame(status, 2))).toBe('sensors[1].status: expected "ok", "stale" or "missing", got "dead"');
    const g = frameJson();
    delete g.g;
    expect(errorOf(() => parseFrame(g, 2))).toBe("g: missing");
  });
});

describe("parseMessage", () => {
  it("a frame may carry a live calibration's progress; a bad one is named", () => {
    const f = frameJson(3) as Record<string, unknown>;
    f.calibration = { state: "hold still", done_s: 1.5, total_s: 3 };
    const m = parseMessage(JSON.stringify(f), 2);
    expect(m.kind === "frame" && m.frame.calibration).toEqual({ state: "hold still", done_s: 1.5, total_s: 3 });
    f.calibration = { state: "hold still", done_s: "1.5", total_s: 3 };
    expect(errorOf(() => parseMessage(JSON.stringify(f), 2))).toMatch(/^calibration: /);
  });

  it("tells frames from command replies", () => {
    const m = parseMessage(JSON.stringify(frameJson(3)), 2);
    expect(m.kind === "frame" && m.frame.seq).toBe(3);
    const r = parseMessage('{"reply":"calibrate","ok":false,"error":"calibration is not available yet"}', 2);
    expect(r).toEqual({ kind: "reply", reply: { reply: "calibrate", ok: false, error: "calibration is not available yet" } });
    expect(parseMessage('{"reply":null,"ok":false,"error":"not JSON"}', 2).kind).toBe("reply");
    expect(errorOf(() => parseMessage('{"reply":3,"ok":false}', 2))).toBe("reply: expected a string, got number 3");
    expect(errorOf(() => parseMessage("{", 2))).toMatch(/^message: not JSON/);
    expect(errorOf(() => parseMessage('{"reply":"pause"}', 2))).toBe("reply.ok: missing");
  });

  it("sameGeometry: only what the scene is built from matters", () => {
    const a = parseRobot(copy(ROBOT));
    expect(sameGeometry(a, parseRobot({ ...copy(ROBOT), name: "other", rate_hz: 50 }))).toBe(true);
    expect(sameGeometry(a, parseRobot({ ...copy(ROBOT), d2_mm: [25, 31] }))).toBe(false);
    expect(sameGeometry(a, parseRobot({ ...copy(ROBOT), tool: { xyz_mm: [0, 0, 41], rpy_deg: [0, 0, 0] } }))).toBe(false);
  });
});

describe("the fast frame check", () => {
  // Corrupt one leaf or key of a valid frame in every way the JSON could be wrong, and check
  // that the fast check (frameIsValid) and the detailed one (checkFrame) agree on each.
  const BAD_VALUES: unknown[] = ["1", null, -1, 1.5, 0, [], {}, true, [1, 2], undefined];

  function paths(v: unknown, prefix: (string | number)[] = []): (string | number)[][] {
    if (v === null || typeof v !== "object") return [prefix];
    const keys = Array.isArray(v) ? v.map((_, i) => i) : Object.keys(v);
    return [prefix, ...keys.flatMap((k) => paths((v as Record<string | number, unknown>)[k], [...prefix, k]))];
  }

  function corrupted(path: (string | number)[], value: unknown, frame: () => Record<string, unknown>): unknown {
    const j = JSON.parse(JSON.stringify(frame())) as Record<string | number, unknown>;
    if (path.length === 0) return value;
    let o = j as Record<string | number, unknown>;
    for (const k of path.slice(0, -1)) o = o[k] as Record<string | number, unknown>;
    const last = path[path.length - 1];
    if (value === undefined) {
      if (Array.isArray(o)) o.splice(last as number, 1);
      else delete o[last];
    } else o[last] = value;
    return j;
  }

  it.each([["direct", frameJson], ["chain", chainFrameJson]])("agrees with checkFrame on every single corruption of a %s frame", (_, frame) => {
    let invalid = 0, total = 0;
    for (const path of paths(frame()))
      for (const value of BAD_VALUES) {
        const fast = frameIsValid(corrupted(path, value, frame), 2);
        let slow = true;
        try {
          checkFrame(corrupted(path, value, frame), 2);
        } catch (e) {
          expect(e).toBeInstanceOf(ProtocolError);
          slow = false;
        }
        expect(fast, `${path.join(".")} = ${JSON.stringify(value)}`).toBe(slow);
        total++;
        if (!fast) invalid++;
      }
    expect(total).toBeGreaterThan(500);
    expect(invalid).toBeGreaterThan(total / 2); // most corruptions are errors; some are allowed (null poses)
  });

  it("normalises like checkFrame", () => {
    const a = frameJson(), b = frameJson();
    for (const j of [a, b]) {
      (j.g as { xyz_mm: unknown[] }).xyz_mm[1] = null;
      delete j.paused;
      delete (j.sensors as Record<string, unknown>[])[0].twist_deg;
    }
    expect(frameIsValid(a, 2)).toBe(true);
    expect(a).toEqual(checkFrame(b, 2));
  });
});
