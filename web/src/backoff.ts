// Reconnect delays: exponential from initialMs up to maxMs, each with +-jitter (a fraction)
// so that several pages do not hammer a restarting server in step; reset() after a success.

export interface BackoffOptions {
  initialMs?: number;
  maxMs?: number;
  factor?: number;
  jitter?: number; // 0.2: each delay uniformly within +-20% of the nominal one
  random?: () => number; // [0, 1), injectable for tests
}

export class Backoff {
  readonly initialMs: number;
  readonly maxMs: number;
  readonly factor: number;
  readonly jitter: number;
  private readonly random: () => number;
  private attempt = 0;

  constructor({ initialMs = 250, maxMs = 5000, factor = 2, jitter = 0.2, random = Math.random }: BackoffOptions = {}) {
    if (!(initialMs > 0) || !(maxMs >= initialMs) || !(factor >= 1) || !(jitter >= 0 && jitter < 1))
      throw new RangeError("backoff needs 0 < initialMs <= maxMs, factor >= 1, 0 <= jitter < 1");
    this.initialMs = initialMs;
    this.maxMs = maxMs;
    this.factor = factor;
    this.jitter = jitter;
    this.random = random;
  }

  /** Attempts since the last reset. */
  get attempts(): number {
    return this.attempt;
  }

  /** The delay before the next attempt (ms), and count the attempt. */
  next(): number {
    const nominal = Math.min(this.maxMs, this.initialMs * Math.pow(this.factor, this.attempt));
    this.attempt++;
    const delay = nominal * (1 + this.jitter * (2 * this.random() - 1));
    return Math.round(Math.min(this.maxMs, delay));
  }

  reset(): void {
    this.attempt = 0;
  }
}
