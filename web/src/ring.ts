// A fixed-capacity ring of timestamped 3D points (G's recent path for the trail and the plot).
// Preallocated typed arrays; push overwrites the oldest point when full. Nothing allocates.

export class PointRing {
  readonly capacity: number;
  readonly t: Float64Array; // physical storage; use at(i) for the logical order
  readonly xyz: Float64Array;
  private head = 0; // physical index of the next write
  private count = 0;

  constructor(capacity: number) {
    if (!Number.isInteger(capacity) || capacity < 1) throw new RangeError(`capacity must be an integer >= 1, got ${capacity}`);
    this.capacity = capacity;
    this.t = new Float64Array(capacity);
    this.xyz = new Float64Array(3 * capacity);
  }

  get size(): number {
    return this.count;
  }

  clear(): void {
    this.head = 0;
    this.count = 0;
  }

  /** Time of the newest point (NaN when empty). */
  get newestT(): number {
    return this.count === 0 ? NaN : this.t[(this.head - 1 + this.capacity) % this.capacity];
  }

  /**
   * Append a point. minDt_s > 0 thins the input: a point less than minDt_s after the newest
   * one is dropped (returns false). A point earlier than the newest (a replay looping, a
   * server restart) clears the ring first: the path would otherwise jump back in time.
   */
  push(t_s: number, x: number, y: number, z: number, minDt_s = 0): boolean {
    if (this.count > 0) {
      const last = this.newestT;
      if (t_s < last) this.clear();
      else if (t_s - last < minDt_s) return false;
    }
    const h = this.head;
    this.t[h] = t_s;
    this.xyz[3 * h] = x;
    this.xyz[3 * h + 1] = y;
    this.xyz[3 * h + 2] = z;
    this.head = (h + 1) % this.capacity;
    if (this.count < this.capacity) this.count++;
    return true;
  }

  /** Physical index of the i-th point, oldest first (0 <= i < size). */
  at(i: number): number {
    return (this.head - this.count + i + this.capacity) % this.capacity;
  }

  /** Index (logical, oldest first) of the first point with t >= t_s, or size if none. */
  firstAtOrAfter(t_s: number): number {
    let lo = 0, hi = this.count; // times are non-decreasing in logical order
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (this.t[this.at(mid)] < t_s) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }
}
