import { describe, expect, it } from "vitest";
import { age, calibrateText, calibrationProgressText, DASH, fixed, healthCounts, namesNotOk, replyText, runTime, sensorRowState } from "./format";
import type { SensorHealth } from "./protocol";

const sensor = (platform: number, status: SensorHealth["status"], twist_deg: number | null, age_ms: number | null = 3): SensorHealth => ({ platform, status, twist_deg, age_ms });

describe("format", () => {
  it("fixed: decimals, no negative zero, a dash for missing values", () => {
    expect(fixed(12.345, 2)).toBe("12.35");
    expect(fixed(-0.0004, 2)).toBe("0.00");
    expect(fixed(-0.4, 0)).toBe("0");
    expect(fixed(-0.006, 2)).toBe("-0.01");
    expect(fixed(null, 1)).toBe(DASH);
    expect(fixed(NaN, 1)).toBe(DASH);
  });

  it("runTime: seconds since the run started, then m:ss, then h:mm:ss", () => {
    expect(runTime(0)).toBe("0.0 s");
    expect(runTime(12.34)).toBe("12.3 s");
    expect(runTime(844.2)).toBe("14:04");
    expect(runTime(3723.9)).toBe("1:02:03");
    expect(runTime(null)).toBe(DASH);
    expect(runTime(-1)).toBe(DASH);
  });

  it("age: ms below a second, then seconds and minutes", () => {
    expect(age(12.4)).toBe("12");
    expect(age(1234)).toBe("1.2 s");
    expect(age(125_000)).toBe("2 min");
    expect(age(null)).toBe(DASH);
  });

  it("sensor rows: missing and stale from the server first, then the chain's distrust, then a large |twist|", () => {
    expect(sensorRowState({ ...sensor(3, "ok", 7), distrusted: true }, 5)).toBe("distrusted");
    expect(sensorRowState({ ...sensor(3, "stale", 0), distrusted: true }, 5)).toBe("stale");
    expect(sensorRowState({ ...sensor(4, "ok", 18), heading_residual_deg: 0.1, distrusted: false }, 5)).toBe("ok"); // the chain trusts it
    expect(sensorRowState(sensor(1, "ok", 0.5), 5)).toBe("ok");
    expect(sensorRowState(sensor(1, "ok", -7.5), 5)).toBe("twist");
    expect(sensorRowState(sensor(1, "stale", 9), 5)).toBe("stale");
    expect(sensorRowState(sensor(2, "missing", null, null), 5)).toBe("missing");
    expect(sensorRowState(sensor(0, "ok", null), 5)).toBe("ok");
    const sensors = [sensor(0, "ok", null), sensor(1, "ok", 6), sensor(2, "stale", 0), sensor(3, "missing", null, null), sensor(4, "ok", -1)];
    expect(healthCounts(sensors, 5, { ok: 9, stale: 9, missing: 9, distrusted: 9, twist: 9 })).toEqual({ ok: 2, stale: 1, missing: 1, distrusted: 0, twist: 1 });
    sensors[4].distrusted = true;
    expect(healthCounts(sensors, 5, { ok: 0, stale: 0, missing: 0, distrusted: 0, twist: 0 }).distrusted).toBe(1);
    expect(namesNotOk(sensors)).toBe("P2, P3");
  });

  it("calibration: the progress, the twist before and after, the file; a refusal as it came", () => {
    expect(calibrationProgressText({ done_s: 1.25, total_s: 3 })).toBe("calibrate: hold the robot still in the reference pose: 1.3 of 3 s");
    const reply = { reply: "calibrate", ok: true, file: "/run/calibration-1.toml", twist_before_deg: [1.234, -0.5], twist_after_deg: [0.001, -0.0001] };
    expect(calibrateText(reply)).toBe("calibrate: applied; twist per joint before 1.23 -0.50 deg, after 0.00 0.00 deg; wrote /run/calibration-1.toml");
    expect(calibrateText({ reply: "calibrate", ok: false, error: "P3 moved" })).toBe("calibrate: P3 moved");
  });

  it("replies: the error when refused, the extra fields when done", () => {
    expect(replyText("calibrate", { reply: "calibrate", ok: false, error: "calibration is not available yet" })).toBe("calibrate: calibration is not available yet");
    expect(replyText("pause", { reply: "pause", ok: true, paused: true })).toBe("pause: ok (paused true)");
    expect(replyText("record", { reply: "record", ok: true, dir: "/tmp/run1" })).toBe("record: ok (dir /tmp/run1)");
    expect(replyText("resume", { reply: "resume", ok: true })).toBe("resume: ok");
  });
});
