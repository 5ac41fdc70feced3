// The server API, version 1 (docs/api.md): /api/robot, /api/frame and the /ws messages.
// Everything that comes off the network goes through parseRobot / parseMessage, which check
// types and lengths and name the offending field, so the rest of the viewer can trust it.
// Units: mm, degrees, seconds. Poses are in P0's frame, rpy = ZYX (docs/conventions.md).

export const API_VERSION = 1;

export type Vec3 = [number, number, number];

export interface Pose {
  xyz_mm: Vec3;
  rpy_deg: Vec3; // roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)
}

/** Numbers read by index: an array of a JSON frame, or a view into a binary frame's Float64Array (binary.ts). */
export interface Numbers {
  [i: number]: number;
  readonly length: number;
}

/** A pose of a frame: 3 + 3 numbers, NaN where the JSON has null. */
export interface FramePose {
  xyz_mm: Numbers;
  rpy_deg: Numbers; // roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)
}

export interface SensorInfo {
  platform: number;
  node: number | null;
  port: string | null;
  can_id: number | null;
  rpy_deg: Vec3;
}

export interface RobotInfo {
  api_version: number;
  name: string;
  modules: number;
  d1_mm: number[];
  d2_mm: number[];
  joint_order: "yx" | "xy";
  tool: Pose;
  sensors: SensorInfo[];
  rate_hz: number;
}

export type SensorStatus = "ok" | "stale" | "missing";

export interface SensorHealth {
  platform: number;
  age_ms: number | null; // null: never heard from
  status: SensorStatus;
  twist_deg: number | null; // twist of joint i (between P(i-1) and Pi); null for sensor 0
  // with the chain estimator only (docs/api.md): measured minus fitted heading (null: left out),
  // and whether the fit distrusts this sensor's heading; parsing fills null and false otherwise
  heading_residual_deg?: number | null;
  distrusted?: boolean;
}

/** The chain estimator's figures of a frame (docs/estimators.md, "Health"). */
export interface ChainHealth {
  iterations: number;
  converged: boolean;
  cost: number | null;
  at_limit: number;
  unobservable: number[]; // joints 1..n whose rotation about the vertical no tilt sees
}

/**
 * A frame. Joint angles and poses that depend on a missing sensor (never heard) are NaN
 * (null in the JSON); the pipeline masks a missing sensor's joints and every pose above it.
 */
export interface Frame {
  t_s: number; // on the source's clock (a replay's timestamps, the machine's monotonic clock live)
  run_s: number | null; // seconds since the run started (null from a server that does not send it)
  seq: number;
  joints_deg: Numbers[]; // [theta_x, theta_y] per joint 1..n
  platforms: FramePose[]; // P1..Pn
  g: FramePose;
  sensors: SensorHealth[]; // P0..Pn
  chain?: ChainHealth; // with --estimator chain only
  latency_ms: number | null;
  degraded: boolean;
  paused: boolean;
  recording: boolean;
  calibration?: CalibrationProgress; // present while a live calibration collects frames (docs/api.md)
}

/** A live calibration's progress, in the frames while it runs: hold still for total_s. */
export interface CalibrationProgress {
  state: string;
  done_s: number;
  total_s: number;
}

export interface Reply {
  reply: string | null; // null: the server could not read the command
  ok: boolean;
  error?: string;
  [key: string]: unknown;
}

export type Message = { kind: "frame"; frame: Frame } | { kind: "reply"; reply: Reply };

export class ProtocolError extends Error {
  constructor(where: string, what: string) {
    super(`${where}: ${what}`);
    this.name = "ProtocolError";
  }
}

type Obj = Record<string, unknown>;

function describe(v: unknown): string {
  if (v === null) return "null";
  if (Array.isArray(v)) return `an array of ${v.length}`;
  if (typeof v === "string") return JSON.stringify(v.length > 40 ? v.slice(0, 40) + "..." : v);
  return typeof v === "object" ? "an object" : `${typeof v} ${String(v)}`;
}

function object(v: unknown, where: string): Obj {
  if (typeof v !== "object" || v === null || Array.isArray(v)) throw new ProtocolError(where, `expected an object, got ${describe(v)}`);
  return v as Obj;
}

function field(o: Obj, key: string, where: string): unknown {
  if (!(key in o)) throw new ProtocolError(where ? `${where}.${key}` : key, "missing");
  return o[key];
}

function num(v: unknown, where: string): number {
  if (typeof v !== "number" || !Number.isFinite(v)) throw new ProtocolError(where, `expected a finite number, got ${describe(v)}`);
  return v;
}

function numOrNull(v: unknown, where: string): number | null {
  return v === null || v === undefined ? null : num(v, where);
}

function int(v: unknown, where: string, min = -Infinity): number {
  const x = num(v, where);
  if (!Number.isInteger(x) || x < min) throw new ProtocolError(where, `expected an integer >= ${min}, got ${x}`);
  return x;
}

function bool(v: unknown, where: string): boolean {
  if (typeof v !== "boolean") throw new ProtocolError(where, `expected true or false, got ${describe(v)}`);
  return v;
}

function optBool(o: Obj, key: string, where: string): boolean {
  return key in o ? bool(o[key], `${where}${key}`) : false;
}

function str(v: unknown, where: string): string {
  if (typeof v !== "string") throw new ProtocolError(where, `expected a string, got ${describe(v)}`);
  return v;
}

function array(v: unknown, where: string, length?: number): unknown[] {
  if (!Array.isArray(v)) throw new ProtocolError(where, `expected an array, got ${describe(v)}`);
  if (length !== undefined && v.length !== length) throw new ProtocolError(where, `expected ${length} items, got ${v.length}`);
  return v;
}

function vec3(v: unknown, where: string): Vec3 {
  const a = array(v, where, 3);
  return [num(a[0], `${where}[0]`), num(a[1], `${where}[1]`), num(a[2], `${where}[2]`)];
}

/**
 * Check an array of `length` numbers in place, turning null (the server's NaN: a value that
 * depends on a missing sensor) into NaN, so that the rest of the viewer sees numbers only.
 */
function numbersOrNaN(v: unknown, where: string, length: number): void {
  const a = array(v, where, length);
  for (let k = 0; k < length; k++) {
    if (a[k] === null) a[k] = NaN;
    else if (!Number.isNaN(a[k])) num(a[k], `${where}[${k}]`); // NaN: normalised already
  }
}

/** A pose whose numbers may be null (-> NaN) in a frame; finite in the robot description. */
function pose(v: unknown, where: string, nullable: boolean): Pose {
  const o = object(v, where);
  // Validated in place: the parsed JSON arrays are kept (no copies per frame).
  for (const key of ["xyz_mm", "rpy_deg"]) {
    if (nullable) numbersOrNaN(field(o, key, where), `${where}.${key}`, 3);
    else vec3(field(o, key, where), `${where}.${key}`);
  }
  return o as unknown as Pose;
}

/** GET /api/robot. */
export function parseRobot(json: unknown): RobotInfo {
  const o = object(json, "robot");
  const version = int(field(o, "api_version", ""), "api_version");
  if (version !== API_VERSION) throw new ProtocolError("api_version", `this viewer speaks version ${API_VERSION}, the server ${version}`);
  const modules = int(field(o, "modules", ""), "modules", 1);
  const lengths = (key: string): number[] =>
    array(field(o, key, ""), key, modules).map((v, i) => {
      const x = num(v, `${key}[${i}]`);
      if (x < 0) throw new ProtocolError(`${key}[${i}]`, `expected a length >= 0 mm, got ${x}`);
      return x;
    });
  const order = str(field(o, "joint_order", ""), "joint_order");
  if (order !== "yx" && order !== "xy") throw new ProtocolError("joint_order", `expected "yx" or "xy", got ${describe(order)}`);
  const sensors = "sensors" in o ? array(o.sensors, "sensors") : [];
  return {
    api_version: version,
    name: "name" in o ? str(o.name, "name") : "robot",
    modules,
    d1_mm: lengths("d1_mm"),
    d2_mm: lengths("d2_mm"),
    joint_order: order,
    tool: pose(field(o, "tool", ""), "tool", false),
    sensors: sensors.map((v, i) => {
      const s = object(v, `sensors[${i}]`);
      const w = `sensors[${i}]`;
      return {
        platform: int(field(s, "platform", w), `${w}.platform`, 0),
        node: numOrNull(s.node, `${w}.node`),
        port: s.port === null || s.port === undefined ? null : str(s.port, `${w}.port`),
        can_id: numOrNull(s.can_id, `${w}.can_id`),
        rpy_deg: s.rpy_deg === undefined ? [0, 0, 0] : vec3(s.rpy_deg, `${w}.rpy_deg`),
      };
    }),
    rate_hz: "rate_hz" in o && o.rate_hz !== null ? num(o.rate_hz, "rate_hz") : 0,
  };
}

/** GET /api/robots (a server with Zenoh on): the robots alive on the network, which one it shows, and
 * whether it can show another (`snakesense view`: the `view` command). */
export interface RobotsInfo {
  robots: { name: string; alive_s: number }[];
  showing: string | null;
  switchable: boolean;
}

export function parseRobots(json: unknown): RobotsInfo {
  const o = object(json, "robots");
  const version = int(field(o, "api_version", ""), "api_version");
  if (version !== API_VERSION) throw new ProtocolError("api_version", `this viewer speaks version ${API_VERSION}, the server ${version}`);
  return {
    robots: array(field(o, "robots", ""), "robots").map((v, i) => {
      const r = object(v, `robots[${i}]`);
      return { name: str(field(r, "name", `robots[${i}]`), `robots[${i}].name`), alive_s: num(field(r, "alive_s", `robots[${i}]`), `robots[${i}].alive_s`) };
    }),
    showing: o.showing === undefined || o.showing === null ? null : str(o.showing, "showing"),
    switchable: o.switchable === true,
  };
}

const STATUSES: readonly string[] = ["ok", "stale", "missing"];

/**
 * A frame (GET /api/frame or a /ws message) of a robot with `modules` modules, checked and
 * normalised in place (null numbers -> NaN, absent flags -> false, absent ages and run_s -> null).
 * The check of every message runs without building strings (frameIsValid); only a bad
 * frame is walked again by checkFrame to name the field at fault.
 */
export function parseFrame(json: unknown, modules: number): Frame {
  if (frameIsValid(json, modules)) return json as Frame;
  return checkFrame(json, modules); // throws the ProtocolError naming the field
}

/** The detailed check: throws a ProtocolError naming the first field at fault. */
export function checkFrame(json: unknown, modules: number): Frame {
  const o = object(json, "frame");
  num(field(o, "t_s", ""), "t_s");
  o.run_s = numOrNull(o.run_s, "run_s");
  int(field(o, "seq", ""), "seq", 0);
  const joints = array(field(o, "joints_deg", ""), "joints_deg", modules);
  for (let j = 0; j < modules; j++) numbersOrNaN(joints[j], `joints_deg[${j}]`, 2);
  const platforms = array(field(o, "platforms", ""), "platforms", modules);
  for (let j = 0; j < modules; j++) pose(platforms[j], `platforms[${j}]`, true);
  pose(field(o, "g", ""), "g", true);
  const sensors = array(field(o, "sensors", ""), "sensors", modules + 1);
  for (let i = 0; i <= modules; i++) {
    const w = `sensors[${i}]`;
    const s = object(sensors[i], w);
    int(field(s, "platform", w), `${w}.platform`, 0);
    s.age_ms = numOrNull(s.age_ms, `${w}.age_ms`);
    const status = str(field(s, "status", w), `${w}.status`);
    if (!STATUSES.includes(status)) throw new ProtocolError(`${w}.status`, `expected "ok", "stale" or "missing", got ${describe(status)}`);
    s.twist_deg = numOrNull(s.twist_deg, `${w}.twist_deg`);
    s.heading_residual_deg = numOrNull(s.heading_residual_deg, `${w}.heading_residual_deg`);
    s.distrusted = optBool(s, "distrusted", `${w}.`);
  }
  if ("chain" in o) {
    const c = object(o.chain, "chain");
    int(field(c, "iterations", "chain"), "chain.iterations", 0);
    bool(field(c, "converged", "chain"), "chain.converged");
    c.cost = numOrNull(c.cost, "chain.cost");
    int(field(c, "at_limit", "chain"), "chain.at_limit", 0);
    array(field(c, "unobservable", "chain"), "chain.unobservable").forEach((j, k) => int(j, `chain.unobservable[${k}]`, 1));
  }
  o.latency_ms = numOrNull(o.latency_ms, "latency_ms");
  o.degraded = optBool(o, "degraded", "");
  o.paused = optBool(o, "paused", "");
  o.recording = optBool(o, "recording", "");
  if (!calibrationIsValid(o.calibration)) throw new ProtocolError("calibration", "expected {state, done_s, total_s} with finite numbers");
  return o as unknown as Frame;
}

// ---- the fast check: the same rules as checkFrame, no strings, no allocation ----

function isObj(v: unknown): v is Obj {
  return typeof v === "object" && v !== null && !Array.isArray(v);
}

function isFiniteNum(v: unknown): boolean {
  return typeof v === "number" && Number.isFinite(v);
}

/** null or a finite number; undefined (absent) becomes null. */
function fixNumOrNull(o: Obj, key: string): boolean {
  const v = o[key];
  if (v === undefined) o[key] = null;
  else if (v !== null && !isFiniteNum(v)) return false;
  return true;
}

function fixNumbers(v: unknown, length: number): boolean {
  if (!Array.isArray(v) || v.length !== length) return false;
  for (let k = 0; k < length; k++) {
    const x = v[k];
    if (x === null) v[k] = NaN;
    else if (!isFiniteNum(x) && !Number.isNaN(x)) return false;
  }
  return true;
}

function fixPose(v: unknown): boolean {
  return isObj(v) && fixNumbers(v.xyz_mm, 3) && fixNumbers(v.rpy_deg, 3);
}

function fixFlag(o: Obj, key: string): boolean {
  const v = o[key];
  if (v === undefined) o[key] = false;
  else if (typeof v !== "boolean") return false;
  return true;
}

function isCount(v: unknown, min: number): boolean {
  return Number.isInteger(v) && (v as number) >= min;
}

function chainIsValid(c: unknown): boolean {
  if (!isObj(c) || !isCount(c.iterations, 0) || typeof c.converged !== "boolean" || !isCount(c.at_limit, 0)) return false;
  if (!fixNumOrNull(c, "cost") || !Array.isArray(c.unobservable)) return false;
  return c.unobservable.every((j) => isCount(j, 1));
}

/** Whether json is a valid frame of `modules` modules; normalises it in place like checkFrame. */
export function frameIsValid(json: unknown, modules: number): boolean {
  if (!isObj(json)) return false;
  const o = json;
  if (!isFiniteNum(o.t_s) || !fixNumOrNull(o, "run_s") || !Number.isInteger(o.seq) || (o.seq as number) < 0) return false;
  const joints = o.joints_deg, platforms = o.platforms, sensors = o.sensors;
  if (!Array.isArray(joints) || joints.length !== modules) return false;
  for (let j = 0; j < modules; j++) if (!fixNumbers(joints[j], 2)) return false;
  if (!Array.isArray(platforms) || platforms.length !== modules) return false;
  for (let j = 0; j < modules; j++) if (!fixPose(platforms[j])) return false;
  if (!fixPose(o.g)) return false;
  if (!Array.isArray(sensors) || sensors.length !== modules + 1) return false;
  for (let i = 0; i <= modules; i++) {
    const s = sensors[i];
    if (!isObj(s) || !Number.isInteger(s.platform) || (s.platform as number) < 0) return false;
    if (s.status !== "ok" && s.status !== "stale" && s.status !== "missing") return false;
    if (!fixNumOrNull(s, "age_ms") || !fixNumOrNull(s, "twist_deg")) return false;
    if (!fixNumOrNull(s, "heading_residual_deg") || !fixFlag(s, "distrusted")) return false;
  }
  if (o.chain !== undefined && !chainIsValid(o.chain)) return false;
  return fixNumOrNull(o, "latency_ms") && fixFlag(o, "degraded") && fixFlag(o, "paused") && fixFlag(o, "recording") && calibrationIsValid(o.calibration);
}

/** Absent, or a calibration progress with finite done_s and total_s. */
function calibrationIsValid(c: unknown): boolean {
  return c === undefined || (isObj(c) && typeof c.state === "string" && isFiniteNum(c.done_s) && isFiniteNum(c.total_s));
}

/** One /ws text message: a frame, or the reply to a control command (binary frames: binary.ts). */
export function parseMessage(text: string, modules: number): Message {
  let json: unknown;
  try {
    json = JSON.parse(text);
  } catch (e) {
    throw new ProtocolError("message", `not JSON (${(e as Error).message})`);
  }
  const o = object(json, "message");
  if ("reply" in o) {
    if (o.reply !== null) str(o.reply, "reply");
    bool(field(o, "ok", "reply"), "reply.ok");
    if ("error" in o && o.error !== null) str(o.error, "reply.error");
    return { kind: "reply", reply: o as Reply };
  }
  return { kind: "frame", frame: parseFrame(o, modules) };
}

/** Two robot descriptions that need the same 3D scene (everything the scene is built from). */
export function sameGeometry(a: RobotInfo, b: RobotInfo): boolean {
  const same = (x: number[], y: number[]) => x.length === y.length && x.every((v, i) => v === y[i]);
  return (
    a.modules === b.modules &&
    same(a.d1_mm, b.d1_mm) &&
    same(a.d2_mm, b.d2_mm) &&
    same(a.tool.xyz_mm, b.tool.xyz_mm) &&
    same(a.tool.rpy_deg, b.tool.rpy_deg)
  );
}
