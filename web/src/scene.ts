// The 3D view (three.js). Built once per robot (setRobot); per frame only transforms and
// vertex positions change, in place (update). Robot coordinates are mm in P0's frame with
// z up; three.js is y-up, so everything robot-side hangs under `root`, turned -90 deg about x.

import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { backbonePointCount, backbonePoints, jointCentres, straightLengthMm } from "./kinematics";
import { matrix4FromPose } from "./pose";
import type { Frame, RobotInfo } from "./protocol";
import type { RowState } from "./format";
import { PointRing } from "./ring";
import { niceStep } from "./plot";
import { fitDistance, reachRadiusMm } from "./view";

const BACKGROUND = 0x16191e;
const DEFAULT_FLOOR_MM = 200; // the floor drawn before the robot description comes
const DISC_COLOUR = new THREE.Color(0xaebdd0);
const BASE_COLOUR = new THREE.Color(0xd9953f);
const STALE_COLOUR = new THREE.Color(0xe0b030);
const MISSING_COLOUR = new THREE.Color(0xe04848);
const TWIST_COLOUR = new THREE.Color(0xc070e0);
const JOINT_COLOUR = 0xf2f2f2;
const BACKBONE_COLOUR = 0xffd24d;
const G_COLOUR = 0xff4fd8;
const TRAIL_RGB = [0.35, 0.85, 1.0];
const AXIS_RGB = [
  [1.0, 0.3, 0.3],
  [0.3, 0.9, 0.3],
  [0.35, 0.55, 1.0],
];

export interface RenderStats {
  frames: number; // rendered
  lastUpdateMs: number; // scene.update of the newest frame (CPU)
  lastRenderMs: number; // renderer.render (CPU side: the GPU may finish later)
  lastDrawCalls: number; // of the last render
  lastTriangles: number;
  lastLines: number;
}

interface RobotMeshes {
  group: THREE.Group;
  discs: THREE.InstancedMesh; // P0..Pn
  joints: THREE.InstancedMesh; // U-joint centres 1..n
  axes: THREE.LineSegments; // P0..Pn and G, 3 axes each
  axesPositions: Float32Array;
  backbone: THREE.Line; // P0, J1, P1, ..., Pn, G
  backbonePositions: Float32Array;
  g: THREE.Mesh;
  trail: THREE.Line;
  trailPositions: Float32Array;
  trailColours: Float32Array;
  centres: Float64Array;
  platformAxisMm: number;
  gAxisMm: number;
  straightMm: number;
  reachMm: number; // G's reach from P0: the view fits this sphere
  states: (RowState | "")[]; // per platform, what the disc colour shows
}

function isFinitePose(p: Frame["g"]): boolean {
  const x = p.xyz_mm, r = p.rpy_deg;
  return Number.isFinite(x[0] + x[1] + x[2] + r[0] + r[1] + r[2]);
}

/**
 * The WebGL renderer's name, and whether it is a software rasteriser (SwiftShader, llvmpipe:
 * headless browsers, virtual machines). Multisampling there costs more than the whole
 * scene (n = 50 in headless Chromium: 16 fps with it, 55 without), so the view runs
 * without antialiasing on software GL and with it on a GPU.
 */
export function probeRenderer(): { name: string; software: boolean } {
  const canvas = document.createElement("canvas");
  const gl = canvas.getContext("webgl2") ?? canvas.getContext("webgl");
  if (gl === null) return { name: "none", software: false };
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = String(info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return { name, software: /swiftshader|llvmpipe|softpipe|software|basic render/i.test(name) };
}

export class RobotScene {
  readonly renderer: THREE.WebGLRenderer;
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  readonly stats: RenderStats = { frames: 0, lastUpdateMs: 0, lastRenderMs: 0, lastDrawCalls: 0, lastTriangles: 0, lastLines: 0 };
  private readonly scene = new THREE.Scene();
  private readonly root = new THREE.Group(); // robot z up
  private robot: RobotMeshes | null = null;
  private grid: THREE.GridHelper | null = null;
  private worldAxes: THREE.LineSegments | null = null;
  private dirty = true;
  private fitAspect = 0; // the aspect resetView last fitted (a resize refits until the user moves the view)
  private userMoved = false;
  private contextLost = false;
  private drewRobot = false; // a robot drawn since the context was (re)made
  /** Called when the WebGL context is lost (false) and when it is back (true). */
  onContext: ((ok: boolean) => void) | null = null;
  private readonly m = new THREE.Matrix4(); // scratch
  private readonly e = new Float64Array(16); // scratch pose matrix (column-major)
  private readonly v = new THREE.Vector3();

  constructor(private readonly canvas: HTMLCanvasElement, antialias = true) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias, powerPreference: "high-performance" });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(BACKGROUND);
    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 1e5);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = true;
    this.controls.dampingFactor = 0.15;
    this.controls.addEventListener("change", () => (this.dirty = true));
    this.controls.addEventListener("start", () => (this.userMoved = true)); // a drag or wheel by the user
    this.root.rotation.x = -Math.PI / 2; // robot z -> three y, robot y -> three -z
    this.scene.add(this.root);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0xb0b8c8, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);
    // A lost context (the browser's GPU process restarted, a software renderer that gave up)
    // leaves the canvas empty: say so, and draw again once it is restored (three.js restores
    // its own state; nothing else would mark the view as needing a redraw while paused).
    canvas.addEventListener("webglcontextlost", () => {
      this.contextLost = true;
      this.drewRobot = false;
      this.onContext?.(false);
    });
    canvas.addEventListener("webglcontextrestored", () => {
      this.contextLost = false;
      this.renderer.setClearColor(BACKGROUND); // three.js makes its state anew: black otherwise
      this.dirty = true;
      this.onContext?.(true);
    });
    this.setFloor(DEFAULT_FLOOR_MM); // the floor and P0's axes from the start: the pane is never blank
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  /** Whether the view has drawn a robot since the context was (re)made. */
  get showsRobot(): boolean {
    return this.drewRobot && !this.contextLost;
  }

  resize(): void {
    const w = Math.max(1, this.canvas.clientWidth), h = Math.max(1, this.canvas.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    // the view was fitted to another shape of the pane (the first layout, a window resize):
    // fit it again unless the user has moved it since
    if (!this.userMoved && this.fitAspect !== this.camera.aspect) this.resetView();
    this.dirty = true;
  }

  /** Build the meshes for a robot (replacing any previous robot's). */
  setRobot(robot: RobotInfo): void {
    this.disposeRobot();
    const n = robot.modules;
    const straightMm = straightLengthMm(robot.d1_mm, robot.d2_mm, robot.tool.xyz_mm);
    const lengths = robot.d1_mm.map((d, j) => d + robot.d2_mm[j]);
    const moduleMm = Math.max(1, lengths.reduce((a, b) => a + b, 0) / n);
    const group = new THREE.Group();

    const discGeometry = new THREE.CylinderGeometry(0.34 * moduleMm, 0.34 * moduleMm, 0.05 * moduleMm, 40, 1);
    discGeometry.rotateX(Math.PI / 2); // cylinder axis y -> the platform's z
    const discs = new THREE.InstancedMesh(discGeometry, new THREE.MeshLambertMaterial({ color: 0xffffff }), n + 1);
    const jointGeometry = new THREE.SphereGeometry(0.09 * moduleMm, 16, 12);
    const joints = new THREE.InstancedMesh(jointGeometry, new THREE.MeshLambertMaterial({ color: JOINT_COLOUR }), n);

    const bodies = n + 2; // P0..Pn, G
    const axesPositions = new Float32Array(bodies * 3 * 2 * 3);
    const axesColours = new Float32Array(bodies * 3 * 2 * 3);
    for (let b = 0; b < bodies; b++)
      for (let k = 0; k < 3; k++)
        for (let end = 0; end < 2; end++) axesColours.set(AXIS_RGB[k], ((b * 3 + k) * 2 + end) * 3);
    const axesGeometry = new THREE.BufferGeometry();
    axesGeometry.setAttribute("position", new THREE.BufferAttribute(axesPositions, 3).setUsage(THREE.DynamicDrawUsage));
    axesGeometry.setAttribute("color", new THREE.BufferAttribute(axesColours, 3));
    const axes = new THREE.LineSegments(axesGeometry, new THREE.LineBasicMaterial({ vertexColors: true }));

    const backbonePositions = new Float32Array(backbonePointCount(n) * 3);
    const backboneGeometry = new THREE.BufferGeometry();
    backboneGeometry.setAttribute("position", new THREE.BufferAttribute(backbonePositions, 3).setUsage(THREE.DynamicDrawUsage));
    const backbone = new THREE.Line(backboneGeometry, new THREE.LineBasicMaterial({ color: BACKBONE_COLOUR }));

    const g = new THREE.Mesh(new THREE.OctahedronGeometry(0.13 * moduleMm), new THREE.MeshLambertMaterial({ color: G_COLOUR }));

    const trailCapacity = 1024;
    const trailPositions = new Float32Array(trailCapacity * 3);
    const trailColours = new Float32Array(trailCapacity * 4);
    const trailGeometry = new THREE.BufferGeometry();
    trailGeometry.setAttribute("position", new THREE.BufferAttribute(trailPositions, 3).setUsage(THREE.DynamicDrawUsage));
    trailGeometry.setAttribute("color", new THREE.BufferAttribute(trailColours, 4).setUsage(THREE.DynamicDrawUsage));
    trailGeometry.setDrawRange(0, 0);
    const trail = new THREE.Line(trailGeometry, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, depthWrite: false }));

    for (const o of [discs, joints, axes, backbone, g, trail]) {
      o.frustumCulled = false; // they move every frame: never culled on a stale bounding sphere
      group.add(o);
    }
    this.root.add(group);
    this.robot = {
      group, discs, joints, axes, axesPositions, backbone, backbonePositions, g, trail, trailPositions, trailColours,
      centres: new Float64Array(3 * n),
      platformAxisMm: 0.55 * moduleMm,
      gAxisMm: 1.1 * moduleMm,
      straightMm,
      reachMm: reachRadiusMm(robot),
      states: new Array(n + 1).fill(""),
    };
    this.setPlatformStates(new Array<RowState>(n + 1).fill("ok")); // creates the instance colours
    this.setFloor(straightMm);
    this.showStraight(robot);
    this.userMoved = false;
    this.resetView();
  }

  private setFloor(straightMm: number): void {
    if (this.grid) {
      this.scene.remove(this.grid);
      this.grid.geometry.dispose();
      (this.grid.material as THREE.Material).dispose();
    }
    if (this.worldAxes) {
      this.root.remove(this.worldAxes);
      this.worldAxes.geometry.dispose();
      (this.worldAxes.material as THREE.Material).dispose();
    }
    const cell = niceStep(straightMm / 8);
    const half = Math.ceil((1.2 * straightMm) / cell) * cell;
    this.grid = new THREE.GridHelper(2 * half, Math.round((2 * half) / cell), 0x5a616b, 0x30353d);
    // the floor is drawn first and writes no depth: the world x and y axes lie in its plane
    (this.grid.material as THREE.Material).depthWrite = false;
    this.grid.renderOrder = -1;
    this.scene.add(this.grid); // three's xz plane = the robot's xy plane through P0
    // P0's frame (the frame of every pose shown), in the colours of the bodies' axes
    const l = 0.25 * straightMm;
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.Float32BufferAttribute([0, 0, 0, l, 0, 0, 0, 0, 0, 0, l, 0, 0, 0, 0, 0, 0, l], 3));
    geometry.setAttribute("color", new THREE.Float32BufferAttribute([...AXIS_RGB[0], ...AXIS_RGB[0], ...AXIS_RGB[1], ...AXIS_RGB[1], ...AXIS_RGB[2], ...AXIS_RGB[2]], 3));
    this.worldAxes = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.7 }));
    this.root.add(this.worldAxes);
  }

  /** The straight robot (all joints zero) until the first frame comes. */
  private showStraight(robot: RobotInfo): void {
    let z = 0;
    const platforms = robot.d1_mm.map((d1, j) => {
      z += d1 + robot.d2_mm[j];
      return { xyz_mm: [0, 0, z] as [number, number, number], rpy_deg: [0, 0, 0] as [number, number, number] };
    });
    const t = robot.tool.xyz_mm;
    const g = { xyz_mm: [t[0], t[1], z + t[2]] as [number, number, number], rpy_deg: robot.tool.rpy_deg };
    this.applyPoses(platforms, g, robot.d1_mm);
  }

  /** Move everything to a frame's poses. No allocation. */
  update(frame: Frame, d1_mm: readonly number[]): void {
    const t0 = performance.now();
    this.applyPoses(frame.platforms, frame.g, d1_mm);
    this.stats.lastUpdateMs = performance.now() - t0;
  }

  private applyPoses(platforms: Frame["platforms"], g: Frame["g"], d1_mm: readonly number[]): void {
    const r = this.robot;
    if (r === null) return;
    const n = platforms.length, m = this.m, e = this.e;
    // P0: identity
    m.identity();
    r.discs.setMatrixAt(0, m);
    this.writeAxes(0, m.elements, r.platformAxisMm);
    // Bodies with NaN poses (above a missing sensor) are hidden: zero scale, zero-length axes.
    for (let j = 0; j < n; j++) {
      const p = platforms[j];
      if (isFinitePose(p)) {
        matrix4FromPose(e, p.xyz_mm, p.rpy_deg);
        m.fromArray(e);
      } else {
        m.makeScale(0, 0, 0);
      }
      r.discs.setMatrixAt(j + 1, m);
      this.writeAxes(j + 1, m.elements, r.platformAxisMm);
    }
    r.discs.instanceMatrix.needsUpdate = true;
    const gOk = isFinitePose(g);
    if (gOk) matrix4FromPose(e, g.xyz_mm, g.rpy_deg);
    else m.makeScale(0, 0, 0).toArray(e);
    r.g.matrixAutoUpdate = false;
    r.g.matrix.fromArray(e);
    r.g.matrixWorldNeedsUpdate = true;
    this.writeAxes(n + 1, e, r.gAxisMm);
    (r.axes.geometry.attributes.position as THREE.BufferAttribute).needsUpdate = true;

    jointCentres(r.centres, platforms, d1_mm);
    for (let j = 0; j < n; j++) {
      const c = 3 * j;
      if (Number.isFinite(r.centres[c]) && Number.isFinite(r.centres[c + 2])) m.makeTranslation(r.centres[c], r.centres[c + 1], r.centres[c + 2]);
      else m.makeScale(0, 0, 0);
      r.joints.setMatrixAt(j, m);
    }
    r.joints.instanceMatrix.needsUpdate = true;
    backbonePoints(r.backbonePositions, platforms, g, r.centres);
    // the line ends before its first unknown point (everything above a missing sensor is)
    const a = r.backbonePositions;
    let points = 0;
    while (points < a.length / 3 && Number.isFinite(a[3 * points]) && Number.isFinite(a[3 * points + 2])) points++;
    r.backbone.geometry.setDrawRange(0, points);
    (r.backbone.geometry.attributes.position as THREE.BufferAttribute).needsUpdate = true;
    this.dirty = true;
  }

  /** Axis lines of body b from its column-major transform (origin + length * column k). */
  private writeAxes(b: number, e: ArrayLike<number>, lengthMm: number): void {
    const a = this.robot!.axesPositions;
    for (let k = 0; k < 3; k++) {
      const o = (b * 3 + k) * 6;
      a[o] = e[12]; a[o + 1] = e[13]; a[o + 2] = e[14];
      a[o + 3] = e[12] + lengthMm * e[4 * k];
      a[o + 4] = e[13] + lengthMm * e[4 * k + 1];
      a[o + 5] = e[14] + lengthMm * e[4 * k + 2];
    }
  }

  /** G's recent path, fading out over windowS seconds before the newest point. */
  updateTrail(ring: PointRing, windowS: number): void {
    const r = this.robot;
    if (r === null) return;
    const capacity = r.trailPositions.length / 3;
    const tEnd = ring.newestT;
    let first = Number.isNaN(tEnd) ? ring.size : ring.firstAtOrAfter(tEnd - windowS);
    first = Math.max(first, ring.size - capacity);
    const count = ring.size - first;
    for (let i = 0; i < count; i++) {
      const p = ring.at(first + i);
      r.trailPositions[3 * i] = ring.xyz[3 * p];
      r.trailPositions[3 * i + 1] = ring.xyz[3 * p + 1];
      r.trailPositions[3 * i + 2] = ring.xyz[3 * p + 2];
      const fade = 1 - (tEnd - ring.t[p]) / windowS;
      r.trailColours[4 * i] = TRAIL_RGB[0];
      r.trailColours[4 * i + 1] = TRAIL_RGB[1];
      r.trailColours[4 * i + 2] = TRAIL_RGB[2];
      r.trailColours[4 * i + 3] = Math.max(0, fade);
    }
    const geometry = r.trail.geometry;
    (geometry.attributes.position as THREE.BufferAttribute).needsUpdate = true;
    (geometry.attributes.color as THREE.BufferAttribute).needsUpdate = true;
    geometry.setDrawRange(0, count);
    this.dirty = true;
  }

  /** Colour each platform's disc by its sensor's state (P0 keeps the base colour when ok). */
  setPlatformStates(states: readonly RowState[]): void {
    const r = this.robot;
    if (r === null) return;
    let changed = false;
    for (let i = 0; i < states.length && i < r.states.length; i++) {
      if (r.states[i] === states[i]) continue;
      r.states[i] = states[i];
      const s = states[i];
      r.discs.setColorAt(i, s === "stale" ? STALE_COLOUR : s === "missing" ? MISSING_COLOUR : s === "twist" || s === "distrusted" ? TWIST_COLOUR : i === 0 ? BASE_COLOUR : DISC_COLOUR);
      changed = true;
    }
    if (changed && r.discs.instanceColor) {
      r.discs.instanceColor.needsUpdate = true;
      this.dirty = true;
    }
  }

  /**
   * Frame everything G can reach: the sphere about P0 whose radius is the robot's full length
   * (view.ts), seen from the front right and above, with P0 at its centre. The same view for
   * every shape, so the robot and G's trail stay in it as they move.
   */
  resetView(): void {
    this.userMoved = false;
    const r = this.robot;
    const radius = r ? r.reachMm : 100;
    const target = new THREE.Vector3(0, 0, 0); // P0
    const direction = new THREE.Vector3(1.0, 1.1, 1.7).normalize(); // three coordinates: from robot +x, -y, above
    const distance = fitDistance(radius, this.camera.fov, this.camera.aspect);
    this.fitAspect = this.camera.aspect;
    this.camera.position.copy(target).addScaledVector(direction, distance);
    this.camera.near = Math.max(0.1, (distance - radius) / 10);
    this.camera.far = (distance + radius) * 10;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(target);
    this.controls.update();
    this.dirty = true;
  }

  /** Where a point (mm, P0's frame) is in the view: normalised device coordinates, -1..1 inside. */
  project(xyz_mm: readonly number[]): [number, number, number] {
    this.root.updateMatrixWorld();
    this.camera.updateMatrixWorld(); // and its inverse
    const v = this.v.set(xyz_mm[0], xyz_mm[1], xyz_mm[2]).applyMatrix4(this.root.matrixWorld).project(this.camera);
    return [v.x, v.y, v.z];
  }

  /** Render if anything changed (new poses, camera moved, resized). Returns whether it did. */
  render(): boolean {
    if (this.controls.update()) this.dirty = true;
    if (!this.dirty || this.contextLost) return false; // lost: stay dirty, draw once it is back
    const t0 = performance.now();
    this.renderer.render(this.scene, this.camera);
    this.stats.lastRenderMs = performance.now() - t0;
    const info = this.renderer.info.render;
    this.stats.lastDrawCalls = info.calls;
    this.stats.lastTriangles = info.triangles;
    this.stats.lastLines = info.lines;
    this.stats.frames++;
    this.drewRobot = this.robot !== null;
    this.dirty = false;
    return true;
  }

  private disposeRobot(): void {
    const r = this.robot;
    if (r === null) return;
    this.root.remove(r.group);
    r.group.traverse((o) => {
      const mesh = o as THREE.Mesh;
      if (mesh.geometry) mesh.geometry.dispose();
      const material = mesh.material as THREE.Material | THREE.Material[] | undefined;
      if (Array.isArray(material)) material.forEach((x) => x.dispose());
      else material?.dispose();
    });
    r.discs.dispose();
    r.joints.dispose();
    this.robot = null;
  }
}
