import { describe, expect, it } from "vitest";
import { Backoff } from "./backoff";

describe("Backoff", () => {
  it("doubles from the initial delay up to the maximum, without jitter", () => {
    const b = new Backoff({ initialMs: 250, maxMs: 5000, jitter: 0 });
    expect(Array.from({ length: 8 }, () => b.next())).toEqual([250, 500, 1000, 2000, 4000, 5000, 5000, 5000]);
    expect(b.attempts).toBe(8);
    b.reset();
    expect(b.next()).toBe(250);
  });

  it("spreads each delay within +-jitter of the nominal one and never above the maximum", () => {
    const lo = new Backoff({ initialMs: 1000, maxMs: 4000, jitter: 0.2, random: () => 0 });
    const hi = new Backoff({ initialMs: 1000, maxMs: 4000, jitter: 0.2, random: () => 0.999999 });
    expect([lo.next(), lo.next(), lo.next(), lo.next()]).toEqual([800, 1600, 3200, 3200]);
    expect([hi.next(), hi.next(), hi.next(), hi.next()]).toEqual([1200, 2400, 4000, 4000]);
  });

  it("refuses nonsense settings", () => {
    expect(() => new Backoff({ initialMs: 0 })).toThrow(RangeError);
    expect(() => new Backoff({ initialMs: 500, maxMs: 100 })).toThrow(RangeError);
    expect(() => new Backoff({ jitter: 1 })).toThrow(RangeError);
  });
});
