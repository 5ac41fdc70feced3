// The link to `snakesense run`: GET /api/robot, then the /ws stream, and again after any
// failure, with backoff (a restarting server is found again by itself). Control commands go
// over the same socket and resolve with the server's reply. The browser APIs are injected
// (Deps) so that the logic runs under vitest with fakes. Frames come as binary messages
// (/ws?encoding=binary, decoded by binary.ts into one reused Frame) or JSON text (?encoding=json,
// or a server that sends JSON); replies are always JSON text.

import { Backoff } from "./backoff";
import { BinaryFrameDecoder } from "./binary";
import { parseMessage, parseRobot, ProtocolError, type Frame, type Reply, type RobotInfo } from "./protocol";

export interface SocketLike {
  onopen: ((ev: unknown) => void) | null;
  onclose: ((ev: unknown) => void) | null;
  onerror: ((ev: unknown) => void) | null;
  onmessage: ((ev: { data: unknown }) => void) | null;
  binaryType?: string; // set to "arraybuffer": binary frames arrive as ArrayBuffers
  send(data: string): void;
  close(): void;
}

export interface Deps {
  openSocket(url: string): SocketLike;
  fetchJson(url: string): Promise<{ status: number; json: unknown }>;
  setTimer(fn: () => void, ms: number): unknown;
  clearTimer(handle: unknown): void;
}

export type LinkState = "connecting" | "live" | "reconnecting" | "unauthorized" | "incompatible";

export interface Events {
  state(state: LinkState, detail: string): void;
  robot(robot: RobotInfo): void; // after every (re)connect, before its frames
  frame(frame: Frame): void; // a binary frame is the decoder's one Frame object, rewritten by the next: copy what you keep
  badMessage(error: string): void; // a message that is not API v1: counted, the link stays up
}

interface Pending {
  resolve(r: Reply): void;
  reject(e: Error): void;
  timer: unknown;
}

export const HANDLER_SAMPLES = 4096;

export class Connection {
  robot: RobotInfo | null = null;
  state: LinkState = "connecting";
  private socket: SocketLike | null = null;
  private generation = 0; // callbacks of an older socket or request are ignored
  private retryTimer: unknown = null;
  private stopped = true;
  private readonly pending = new Map<string, Pending[]>();
  private decoder: BinaryFrameDecoder | null = null;
  /** Time in the message handler (decode, check, the frame event), ms, of the last HANDLER_SAMPLES
   * messages: bench/bench_viewer.py reads it (window.snakesenseViewer.perf). */
  readonly handlerMs = new Float64Array(HANDLER_SAMPLES);
  handled = 0;

  constructor(
    private readonly urls: { robot: string; ws: string },
    private readonly deps: Deps,
    private readonly events: Events,
    readonly backoff: Backoff = new Backoff(),
  ) {}

  start(): void {
    if (!this.stopped) return;
    this.stopped = false;
    void this.connect();
  }

  stop(): void {
    this.stopped = true;
    this.generation++;
    if (this.retryTimer !== null) this.deps.clearTimer(this.retryTimer);
    this.retryTimer = null;
    this.dropSocket("stopped");
  }

  /** Send a control command ({"cmd": ...}); resolves with the server's reply to it. */
  command(cmd: { cmd: string; [k: string]: unknown }, timeoutMs = 5000): Promise<Reply> {
    const socket = this.socket;
    if (socket === null || this.state !== "live") return Promise.reject(new Error("not connected"));
    return new Promise<Reply>((resolve, reject) => {
      const queue = this.pending.get(cmd.cmd) ?? [];
      const entry: Pending = {
        resolve,
        reject,
        timer: this.deps.setTimer(() => {
          const q = this.pending.get(cmd.cmd);
          const i = q ? q.indexOf(entry) : -1;
          if (q && i >= 0) q.splice(i, 1);
          reject(new Error(`no reply to ${cmd.cmd} within ${timeoutMs} ms`));
        }, timeoutMs),
      };
      queue.push(entry);
      this.pending.set(cmd.cmd, queue);
      socket.send(JSON.stringify(cmd));
    });
  }

  private setState(state: LinkState, detail: string): void {
    this.state = state;
    this.events.state(state, detail);
  }

  private async connect(): Promise<void> {
    const gen = ++this.generation;
    this.setState(this.backoff.attempts === 0 ? "connecting" : "reconnecting", "");
    let robot: RobotInfo;
    try {
      const { status, json } = await this.deps.fetchJson(this.urls.robot);
      if (gen !== this.generation) return;
      if (status === 401 || status === 403) {
        this.retry(gen, "unauthorized", "the server wants a token: open the URL that `snakesense run` printed (with ?token=...)");
        return;
      }
      if (status !== 200) {
        const error = typeof json === "object" && json !== null && "error" in json ? String((json as { error: unknown }).error) : "";
        this.retry(gen, "reconnecting", `GET /api/robot: HTTP ${status}${error ? ` (${error})` : ""}`);
        return;
      }
      robot = parseRobot(json);
    } catch (e) {
      if (gen !== this.generation) return;
      const incompatible = e instanceof ProtocolError;
      this.retry(gen, incompatible ? "incompatible" : "reconnecting", incompatible ? `/api/robot: ${(e as Error).message}` : "server not reachable");
      return;
    }
    this.robot = robot;
    if (this.decoder === null || this.decoder.modules !== robot.modules) this.decoder = new BinaryFrameDecoder(robot.modules);
    this.events.robot(robot);
    const socket = this.deps.openSocket(this.urls.ws);
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.onopen = () => {
      if (gen !== this.generation) return;
      this.backoff.reset();
      this.setState("live", "");
    };
    socket.onmessage = (ev) => {
      if (gen !== this.generation) return;
      const t0 = performance.now();
      this.onMessage(ev.data, robot.modules);
      this.handlerMs[this.handled++ % HANDLER_SAMPLES] = performance.now() - t0;
    };
    socket.onerror = () => {}; // always followed by close
    socket.onclose = () => {
      if (gen !== this.generation) return;
      this.dropSocket("connection closed");
      this.retry(gen, "reconnecting", "connection closed");
    };
  }

  private onMessage(data: unknown, modules: number): void {
    if (data instanceof ArrayBuffer) {
      let frame;
      try {
        frame = this.decoder!.decode(data);
      } catch (e) {
        this.events.badMessage((e as Error).message);
        return;
      }
      this.events.frame(frame);
      return;
    }
    if (typeof data !== "string") {
      this.events.badMessage("a message neither text nor an ArrayBuffer");
      return;
    }
    let msg;
    try {
      msg = parseMessage(data, modules);
    } catch (e) {
      this.events.badMessage((e as Error).message);
      return;
    }
    if (msg.kind === "frame") {
      this.events.frame(msg.frame);
      return;
    }
    const queue = msg.reply.reply === null ? undefined : this.pending.get(msg.reply.reply);
    const entry = queue?.shift();
    if (entry === undefined) return; // a reply to another page's command or after our timeout
    this.deps.clearTimer(entry.timer);
    entry.resolve(msg.reply);
  }

  private dropSocket(why: string): void {
    const socket = this.socket;
    this.socket = null;
    if (socket !== null) {
      socket.onopen = socket.onmessage = socket.onclose = socket.onerror = null;
      try {
        socket.close();
      } catch {
        /* already closed */
      }
    }
    for (const queue of this.pending.values())
      for (const entry of queue.splice(0)) {
        this.deps.clearTimer(entry.timer);
        entry.reject(new Error(why));
      }
  }

  private retry(gen: number, state: LinkState, detail: string): void {
    if (this.stopped || gen !== this.generation) return;
    const delayMs = this.backoff.next();
    this.setState(state, `${detail}; retrying in ${(delayMs / 1000).toFixed(1)} s`);
    this.retryTimer = this.deps.setTimer(() => {
      this.retryTimer = null;
      if (!this.stopped) void this.connect();
    }, delayMs);
  }
}

/** The browser's implementations of Deps. */
export function browserDeps(): Deps {
  return {
    openSocket: (url) => new WebSocket(url) as unknown as SocketLike,
    fetchJson: async (url) => {
      const response = await fetch(url, { cache: "no-store" });
      let json: unknown = null;
      try {
        json = await response.json();
      } catch {
        /* not JSON: the status says enough */
      }
      return { status: response.status, json };
    },
    setTimer: (fn, ms) => window.setTimeout(fn, ms),
    clearTimer: (h) => window.clearTimeout(h as number),
  };
}
