import { describe, expect, it } from "vitest";
import { Backoff } from "./backoff";
import { Connection, type Deps, type LinkState, type SocketLike } from "./connection";
import type { Frame, RobotInfo } from "./protocol";
import { frameJson, ROBOT } from "./testing/fixtures";
import { TESTDATA } from "./testing/testdata";
import { readFileSync } from "node:fs";

class FakeSocket implements SocketLike {
  onopen: ((ev: unknown) => void) | null = null;
  onclose: ((ev: unknown) => void) | null = null;
  onerror: ((ev: unknown) => void) | null = null;
  onmessage: ((ev: { data: unknown }) => void) | null = null;
  binaryType = "blob";
  sent: string[] = [];
  closed = false;
  constructor(readonly url: string) {}
  send(data: string): void {
    this.sent.push(data);
  }
  close(): void {
    this.closed = true;
  }
  // the server's side
  open(): void {
    this.onopen?.({});
  }
  message(data: unknown): void {
    this.onmessage?.({ data: typeof data === "string" || data instanceof ArrayBuffer ? data : JSON.stringify(data) });
  }
  drop(): void {
    this.onclose?.({});
  }
}

/** A fake world: a server that is up or down, sockets we drive, timers we run by hand. */
class World implements Deps {
  up = true;
  status = 200;
  robot: unknown = ROBOT;
  sockets: FakeSocket[] = [];
  timers: { fn: () => void; ms: number; id: number }[] = [];
  fetched: string[] = [];
  private nextId = 1;
  openSocket(url: string): SocketLike {
    const s = new FakeSocket(url);
    this.sockets.push(s);
    return s;
  }
  async fetchJson(url: string) {
    this.fetched.push(url);
    if (!this.up) throw new TypeError("Failed to fetch");
    return { status: this.status, json: this.status === 200 ? this.robot : { error: "a token is needed" } };
  }
  setTimer(fn: () => void, ms: number): unknown {
    const id = this.nextId++;
    this.timers.push({ fn, ms, id });
    return id;
  }
  clearTimer(handle: unknown): void {
    this.timers = this.timers.filter((t) => t.id !== handle);
  }
  /** Run the earliest timer; returns its delay. */
  runTimer(): number {
    this.timers.sort((a, b) => a.ms - b.ms);
    const t = this.timers.shift();
    if (t === undefined) throw new Error("no timer pending");
    t.fn();
    return t.ms;
  }
  get socket(): FakeSocket {
    return this.sockets[this.sockets.length - 1];
  }
}

const settle = () => new Promise((resolve) => setTimeout(resolve, 0));

function setUp() {
  const world = new World();
  const log = { states: [] as [LinkState, string][], robots: [] as RobotInfo[], frames: [] as Frame[], bad: [] as string[] };
  const connection = new Connection(
    { robot: "http://h/api/robot?token=t", ws: "ws://h/ws?token=t" },
    world,
    {
      state: (s, d) => log.states.push([s, d]),
      robot: (r) => log.robots.push(r),
      frame: (f) => log.frames.push(f),
      badMessage: (e) => log.bad.push(e),
    },
    new Backoff({ initialMs: 100, maxMs: 800, jitter: 0 }),
  );
  return { world, log, connection };
}

describe("Connection", () => {
  it("fetches the robot, opens the socket with the token, and delivers frames", async () => {
    const { world, log, connection } = setUp();
    connection.start();
    await settle();
    expect(world.fetched).toEqual(["http://h/api/robot?token=t"]);
    expect(log.robots[0].modules).toBe(2);
    expect(world.socket.url).toBe("ws://h/ws?token=t");
    world.socket.open();
    expect(connection.state).toBe("live");
    world.socket.message(frameJson(1));
    world.socket.message(frameJson(2));
    expect(log.frames.map((f) => f.seq)).toEqual([1, 2]);
  });

  it("decodes binary frames (ArrayBuffer) and reads JSON replies beside them", async () => {
    const { world, log, connection } = setUp();
    world.robot = { ...ROBOT, modules: 3, d1_mm: [20, 25, 30], d2_mm: [25, 25, 25] };
    connection.start();
    await settle();
    expect(world.socket.binaryType).toBe("arraybuffer");
    world.socket.open();
    const bytes = readFileSync(`${TESTDATA}frames/n3-missing.bin`);
    world.socket.message(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
    expect(log.frames.map((f) => [f.seq, f.sensors[2].status])).toEqual([[0, "missing"]]);
    world.socket.message(new ArrayBuffer(8));
    expect(log.bad).toEqual(["binary frame: expected at least 40 bytes, got 8"]);
    const reply = connection.command({ cmd: "pause" });
    world.socket.message({ reply: "pause", ok: true, paused: true });
    expect((await reply).ok).toBe(true);
    expect(connection.handled).toBe(3);
  });

  it("counts bad messages without dropping the link", async () => {
    const { world, log, connection } = setUp();
    connection.start();
    await settle();
    world.socket.open();
    world.socket.message({ ...frameJson(), joints_deg: [[0, 0]] });
    world.socket.message("not json");
    world.socket.message(frameJson(5));
    expect(log.bad).toEqual(["joints_deg: expected 2 items, got 1", expect.stringMatching(/^message: not JSON/)]);
    expect(log.frames.map((f) => f.seq)).toEqual([5]);
    expect(connection.state).toBe("live");
  });

  it("reconnects with growing delays while the server is down, and resets them once back", async () => {
    const { world, log, connection } = setUp();
    connection.start();
    await settle();
    world.socket.open();
    world.up = false;
    world.socket.drop(); // the server restarts
    expect(connection.state).toBe("reconnecting");
    const delays = [];
    for (let i = 0; i < 5; i++) {
      delays.push(world.runTimer());
      await settle();
    }
    expect(delays).toEqual([100, 200, 400, 800, 800]);
    expect(world.sockets.length).toBe(1);
    world.up = true;
    world.runTimer();
    await settle();
    expect(world.sockets.length).toBe(2);
    world.socket.open();
    expect(connection.state).toBe("live");
    expect(log.robots.length).toBe(2); // the robot is fetched again: it may have changed
    world.socket.drop();
    expect(world.runTimer()).toBe(100); // backoff was reset by the successful open
  });

  it("says when a token is needed, and keeps trying", async () => {
    const { world, log, connection } = setUp();
    world.status = 401;
    connection.start();
    await settle();
    expect(connection.state).toBe("unauthorized");
    expect(log.states.at(-1)![1]).toMatch(/token/);
    expect(world.timers.length).toBe(1);
  });

  it("reports an incompatible server as such", async () => {
    const { world, connection } = setUp();
    world.robot = { ...ROBOT, api_version: 9 };
    connection.start();
    await settle();
    expect(connection.state).toBe("incompatible");
  });

  it("matches replies to commands, in order per command, and times out", async () => {
    const { world, connection } = setUp();
    connection.start();
    await settle();
    world.socket.open();
    const pause = connection.command({ cmd: "pause" });
    const calibrate = connection.command({ cmd: "calibrate" });
    const record = connection.command({ cmd: "record", on: true }, 2000);
    expect(world.socket.sent).toEqual(['{"cmd":"pause"}', '{"cmd":"calibrate"}', '{"cmd":"record","on":true}']);
    world.socket.message({ reply: "calibrate", ok: false, error: "calibration is not available yet" });
    world.socket.message({ reply: "pause", ok: true, paused: true });
    await expect(calibrate).resolves.toEqual({ reply: "calibrate", ok: false, error: "calibration is not available yet" });
    await expect(pause).resolves.toMatchObject({ reply: "pause", ok: true });
    expect(world.runTimer()).toBe(2000); // the record command's timeout (the others were cleared)
    await expect(record).rejects.toThrow("no reply to record within 2000 ms");
    expect(world.timers.length).toBe(0);
  });

  it("fails pending commands when the link drops, and refuses commands while down", async () => {
    const { world, connection } = setUp();
    connection.start();
    await settle();
    world.socket.open();
    const pause = connection.command({ cmd: "pause" });
    world.socket.drop();
    await expect(pause).rejects.toThrow("connection closed");
    await expect(connection.command({ cmd: "resume" })).rejects.toThrow("not connected");
  });

  it("ignores a socket that was replaced, and stops cleanly", async () => {
    const { world, log, connection } = setUp();
    connection.start();
    await settle();
    const old = world.socket;
    old.open();
    old.drop();
    world.runTimer();
    await settle();
    old.message(frameJson(9)); // late message of the dead socket
    expect(log.frames.length).toBe(0);
    connection.stop();
    expect(world.socket.closed).toBe(true);
    expect(world.timers.length).toBe(0);
  });
});
