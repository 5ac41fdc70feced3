// Binary frames (docs/api.md, "Binary frames"; the server's encoder: src/snakesense/io/framebin.py):
// /ws?encoding=binary sends each frame as a binary message of fixed layout, little-endian,
// version 1:
//   0 "SSBF" | 4 u8 version | 5 u8 flags | 6 u16 n | 8 u64 seq | 16 f64 t_s | 24 f64 run_s | 32 f64 latency_ms
//   40: f64 joints_deg[n][2], poses[n+1][6] (P1..Pn, G), age_ms[n+1], twist_deg[n]
//       (chain: heading_residual_deg[n+1], cost, iterations, at_limit)
//   then u8 status[n+1] (chain: distrusted[n+1], converged, unobservable[n]),
//   then (calibration flag) u32 length + UTF-8 JSON.
// NaN stands for the JSON's null. The decoder copies the numbers into one Float64Array made once
// per robot, which the Frame it returns views (one object, reused: valid until the next decode);
// per message it makes two typed-array views of the message's buffer and nothing else (a calibration's
// progress, while one runs, is parsed from its JSON).

import { ProtocolError, type ChainHealth, type Frame, type FramePose, type SensorHealth, type SensorStatus } from "./protocol";

export const BINARY_VERSION = 1;
const MAGIC = [0x53, 0x53, 0x42, 0x46]; // "SSBF"
const HEADER_BYTES = 40;
const FLAG_DEGRADED = 1, FLAG_PAUSED = 2, FLAG_RECORDING = 4, FLAG_CHAIN = 8, FLAG_CALIBRATION = 16;
const STATUS: readonly SensorStatus[] = ["ok", "stale", "missing"];
const TWO_32 = 4294967296;

/** Where the parts of a binary frame of `modules` modules are (with or without the chain block). */
export class BinaryLayout {
  readonly floats: number; // f64 values from byte 16: t_s, run_s, latency_ms, then the block at 40
  readonly bytesAt: number; // the u8 block
  readonly byteCount: number;
  readonly size: number; // without a calibration

  constructor(readonly modules: number, readonly chain: boolean) {
    const n = modules, b = modules + 1;
    this.floats = 3 + 2 * n + 6 * b + b + n + (chain ? b + 3 : 0);
    this.bytesAt = 16 + 8 * this.floats;
    this.byteCount = b + (chain ? b + 1 + n : 0);
    this.size = this.bytesAt + this.byteCount;
  }
}

const utf8 = new TextDecoder();

/** Decodes the binary frames of one robot (`modules`) into one reused Frame. */
export class BinaryFrameDecoder {
  /** The frame of the last decode (the same object every time). */
  readonly frame: Frame;
  private readonly values: Float64Array; // t_s, run_s, latency_ms, joints, poses, ages, twists (, chain)
  private readonly layouts: [BinaryLayout, BinaryLayout];
  private readonly chainHealth: ChainHealth = { iterations: 0, converged: false, cost: null, at_limit: 0, unobservable: [] };

  constructor(readonly modules: number) {
    const n = modules, b = modules + 1;
    this.layouts = [new BinaryLayout(n, false), new BinaryLayout(n, true)];
    const v = (this.values = new Float64Array(this.layouts[1].floats));
    const J = 3, P = J + 2 * n;
    const pose = (k: number): FramePose => ({ xyz_mm: v.subarray(P + 6 * k, P + 6 * k + 3), rpy_deg: v.subarray(P + 6 * k + 3, P + 6 * k + 6) });
    const sensors: SensorHealth[] = [];
    for (let i = 0; i < b; i++) sensors.push({ platform: i, age_ms: null, status: "ok", twist_deg: null, heading_residual_deg: null, distrusted: false });
    this.frame = {
      t_s: 0,
      run_s: null,
      seq: 0,
      joints_deg: Array.from({ length: n }, (_, j) => v.subarray(J + 2 * j, J + 2 * j + 2)),
      platforms: Array.from({ length: n }, (_, j) => pose(j)),
      g: pose(n),
      sensors,
      latency_ms: null,
      degraded: false,
      paused: false,
      recording: false,
    };
  }

  /** The frame of one binary message; a ProtocolError names what is wrong with one that is not. */
  decode(buffer: ArrayBuffer): Frame {
    const size = buffer.byteLength;
    if (size < HEADER_BYTES) throw new ProtocolError("binary frame", `expected at least ${HEADER_BYTES} bytes, got ${size}`);
    const u8 = new Uint8Array(buffer);
    if (u8[0] !== MAGIC[0] || u8[1] !== MAGIC[1] || u8[2] !== MAGIC[2] || u8[3] !== MAGIC[3]) throw new ProtocolError("binary frame", "not a snakesense binary frame (magic)");
    if (u8[4] !== BINARY_VERSION) throw new ProtocolError("binary frame", `version ${u8[4]}; this viewer reads version ${BINARY_VERSION}`);
    const flags = u8[5], n = u8[6] | (u8[7] << 8);
    if (n !== this.modules) throw new ProtocolError("binary frame", `a frame of ${n} modules for a robot of ${this.modules}`);
    const chain = (flags & FLAG_CHAIN) !== 0;
    const layout = this.layouts[chain ? 1 : 0];
    if (size < layout.size) throw new ProtocolError("binary frame", `expected ${layout.size} bytes for ${n} modules, got ${size}`);
    const v = this.values, count = layout.floats;
    v.set(new Float64Array(buffer, 16, count));
    for (let k = 0; k < count; k++) {
      const x = v[k];
      if (x === Infinity || x === -Infinity) throw new ProtocolError("binary frame", `an infinite number at float ${k}`);
    }
    const f = this.frame;
    const lo = (u8[8] | (u8[9] << 8) | (u8[10] << 16) | (u8[11] << 24)) >>> 0;
    const hi = (u8[12] | (u8[13] << 8) | (u8[14] << 16) | (u8[15] << 24)) >>> 0;
    f.seq = hi * TWO_32 + lo;
    f.t_s = v[0];
    if (Number.isNaN(f.t_s)) throw new ProtocolError("binary frame", "t_s is NaN");
    f.run_s = Number.isNaN(v[1]) ? null : v[1];
    f.latency_ms = Number.isNaN(v[2]) ? null : v[2];
    f.degraded = (flags & FLAG_DEGRADED) !== 0;
    f.paused = (flags & FLAG_PAUSED) !== 0;
    f.recording = (flags & FLAG_RECORDING) !== 0;
    const b = n + 1, A = 3 + 8 * n + 6, T = A + b, R = T + n; // ages, twists, chain residuals
    const S = layout.bytesAt;
    const sensors = f.sensors;
    for (let i = 0; i < b; i++) {
      const s = sensors[i], code = u8[S + i];
      if (code > 2) throw new ProtocolError(`binary frame: sensors[${i}].status`, `code ${code}; expected 0 ok, 1 stale, 2 missing`);
      s.status = STATUS[code];
      const age = v[A + i];
      s.age_ms = Number.isNaN(age) ? null : age;
      const twist = i === 0 ? NaN : v[T + i - 1];
      s.twist_deg = Number.isNaN(twist) ? null : twist;
      if (chain) {
        const r = v[R + i];
        s.heading_residual_deg = Number.isNaN(r) ? null : r;
        s.distrusted = u8[S + b + i] !== 0;
      } else {
        s.heading_residual_deg = null;
        s.distrusted = false;
      }
    }
    if (chain) {
      const c = this.chainHealth;
      c.cost = Number.isNaN(v[R + b]) ? null : v[R + b];
      c.iterations = v[R + b + 1];
      c.at_limit = v[R + b + 2];
      c.converged = u8[S + 2 * b] !== 0;
      c.unobservable.length = 0;
      for (let j = 0; j < n; j++) if (u8[S + 2 * b + 1 + j] !== 0) c.unobservable.push(j + 1);
      f.chain = c;
    } else f.chain = undefined;
    f.calibration = (flags & FLAG_CALIBRATION) !== 0 ? calibration(buffer, u8, layout.size) : undefined;
    return f;
  }
}

function calibration(buffer: ArrayBuffer, u8: Uint8Array, at: number): Frame["calibration"] {
  if (buffer.byteLength < at + 4) throw new ProtocolError("binary frame: calibration", "the flag is set but the length is missing");
  const length = (u8[at] | (u8[at + 1] << 8) | (u8[at + 2] << 16) | (u8[at + 3] << 24)) >>> 0;
  if (buffer.byteLength < at + 4 + length) throw new ProtocolError("binary frame: calibration", `${length} bytes announced, the frame ends before`);
  let c: unknown;
  try {
    c = JSON.parse(utf8.decode(u8.subarray(at + 4, at + 4 + length)));
  } catch (e) {
    throw new ProtocolError("binary frame: calibration", `not JSON (${(e as Error).message})`);
  }
  const o = c as { state?: unknown; done_s?: unknown; total_s?: unknown };
  if (typeof o !== "object" || o === null || typeof o.state !== "string" || !Number.isFinite(o.done_s) || !Number.isFinite(o.total_s))
    throw new ProtocolError("binary frame: calibration", "expected {state, done_s, total_s} with finite numbers");
  return o as Frame["calibration"];
}
