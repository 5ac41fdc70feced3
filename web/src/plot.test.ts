import { describe, expect, it } from "vitest";
import { axisRange, niceStep } from "./plot";

describe("plot axes", () => {
  it("niceStep rounds up to 1, 2, 5 x 10^k", () => {
    expect([0.3, 1, 1.5, 2.1, 4.9, 7, 10, 23, 0.045].map(niceStep)).toEqual([0.5, 1, 2, 5, 5, 10, 10, 50, 0.05]);
  });

  it("axisRange contains the data, ends on the step, and is at least minSpan wide", () => {
    const [a, b] = axisRange(3.2, 17.9, 2);
    expect(a).toBeLessThanOrEqual(3.2);
    expect(b).toBeGreaterThanOrEqual(17.9);
    expect([a, b]).toEqual([0, 20]);
    const [c, d] = axisRange(100.01, 100.02, 2);
    expect(d - c).toBeGreaterThanOrEqual(2);
    expect(c).toBeLessThanOrEqual(100.01);
    expect(d).toBeGreaterThanOrEqual(100.02);
    expect(axisRange(Infinity, -Infinity, 4)).toEqual([-2, 2]);
  });
});
