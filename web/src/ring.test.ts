import { describe, expect, it } from "vitest";
import { PointRing } from "./ring";

function times(r: PointRing): number[] {
  return Array.from({ length: r.size }, (_, i) => r.t[r.at(i)]);
}

describe("PointRing", () => {
  it("keeps the newest `capacity` points in time order across wrap-around", () => {
    const r = new PointRing(4);
    for (let i = 0; i < 10; i++) r.push(i, 10 * i, 20 * i, 30 * i);
    expect(r.size).toBe(4);
    expect(times(r)).toEqual([6, 7, 8, 9]);
    const p = r.at(0);
    expect([r.xyz[3 * p], r.xyz[3 * p + 1], r.xyz[3 * p + 2]]).toEqual([60, 120, 180]);
    expect(r.newestT).toBe(9);
  });

  it("thins points closer than minDt_s to the newest one", () => {
    const r = new PointRing(100);
    const kept = [0, 0.004, 0.01, 0.015, 0.02, 0.021].map((t) => r.push(t, 0, 0, 0, 0.01));
    expect(kept).toEqual([true, false, true, false, true, false]);
    expect(times(r)).toEqual([0, 0.01, 0.02]);
  });

  it("starts over when time goes back (a looping replay, a restarted server)", () => {
    const r = new PointRing(8);
    for (const t of [5, 6, 7]) r.push(t, 1, 1, 1);
    r.push(0.5, 2, 2, 2);
    expect(times(r)).toEqual([0.5]);
  });

  it("finds the first point at or after a time by bisection, wrapped or not", () => {
    const r = new PointRing(5);
    for (let i = 0; i < 7; i++) r.push(i, 0, 0, 0); // holds 2..6
    expect(r.firstAtOrAfter(-1)).toBe(0);
    expect(r.firstAtOrAfter(2)).toBe(0);
    expect(r.firstAtOrAfter(3.5)).toBe(2);
    expect(r.firstAtOrAfter(6)).toBe(4);
    expect(r.firstAtOrAfter(6.1)).toBe(5);
    r.clear();
    expect(r.size).toBe(0);
    expect(Number.isNaN(r.newestT)).toBe(true);
    expect(r.firstAtOrAfter(0)).toBe(0);
  });

  it("refuses a capacity that is not a positive integer", () => {
    expect(() => new PointRing(0)).toThrow(RangeError);
    expect(() => new PointRing(2.5)).toThrow(RangeError);
  });
});
