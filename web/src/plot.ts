// The strip chart of G's x, y, z over the last seconds (canvas 2D): one strip per axis, each
// scaled to its own data, the newest sample at the right edge.

import { PointRing } from "./ring";

/**
 * A readable range [lo, hi] containing [min, max], at least minSpan wide, ending on a "nice"
 * step; written into out (no allocation) and returned.
 */
export function axisRange(min: number, max: number, minSpan: number, out: [number, number] = [0, 0]): [number, number] {
  if (!Number.isFinite(min) || !Number.isFinite(max)) {
    out[0] = -minSpan / 2;
    out[1] = minSpan / 2;
    return out;
  }
  if (max - min < minSpan) {
    const mid = (min + max) / 2;
    min = mid - minSpan / 2;
    max = mid + minSpan / 2;
  }
  const step = niceStep((max - min) / 4);
  out[0] = Math.floor(min / step) * step;
  out[1] = Math.ceil(max / step) * step;
  return out;
}

/** The nearest of 1, 2, 5 x 10^k at or above x (x > 0). */
export function niceStep(x: number): number {
  const e = Math.pow(10, Math.floor(Math.log10(x)));
  const f = x / e;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * e;
}

const COLOURS = ["#ff5c5c", "#5cd65c", "#5c9dff"]; // x, y, z like the axes
const LABELS = ["x", "y", "z"];

export class GPlot {
  private readonly ctx: CanvasRenderingContext2D;
  private widthPx = 0;
  private heightPx = 0;
  private dpr = 1;
  private font = "";
  private readonly range: [number, number] = [0, 0];

  constructor(
    private readonly canvas: HTMLCanvasElement,
    readonly windowS = 10,
    private readonly minSpanMm = 2,
  ) {
    const ctx = canvas.getContext("2d");
    if (ctx === null) throw new Error("no 2D canvas");
    this.ctx = ctx;
  }

  private fitSize(): void {
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    if (w !== this.widthPx || h !== this.heightPx || dpr !== this.dpr) {
      this.canvas.width = this.widthPx = w;
      this.canvas.height = this.heightPx = h;
      this.dpr = dpr;
      this.font = `${11 * dpr}px system-ui, sans-serif`;
    }
  }

  draw(ring: PointRing): void {
    this.fitSize();
    const { ctx, widthPx: w, heightPx: h, dpr } = this;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const tEnd = ring.newestT;
    const tStart = tEnd - this.windowS;
    const first = Number.isNaN(tEnd) ? ring.size : ring.firstAtOrAfter(tStart);
    const strip = h / 3;
    const labelW = 58 * dpr;
    const plotW = w - labelW - 4 * dpr;
    ctx.font = this.font;
    ctx.textBaseline = "middle";
    for (let k = 0; k < 3; k++) {
      const top = k * strip;
      let lo = Infinity, hi = -Infinity;
      for (let i = first; i < ring.size; i++) {
        const v = ring.xyz[3 * ring.at(i) + k];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
      axisRange(lo, hi, this.minSpanMm, this.range);
      const a = this.range[0], b = this.range[1];
      // frame and labels
      ctx.strokeStyle = "#3a3f47";
      ctx.lineWidth = 1;
      ctx.strokeRect(labelW + 0.5, top + 0.5 + dpr, plotW - 1, strip - 2 * dpr);
      ctx.fillStyle = "#8b929c";
      ctx.textAlign = "right";
      ctx.fillText(b.toFixed(0), labelW - 4 * dpr, top + 7 * dpr);
      ctx.fillText(a.toFixed(0), labelW - 4 * dpr, top + strip - 7 * dpr);
      ctx.fillStyle = COLOURS[k];
      ctx.textAlign = "left";
      const newest = ring.size > 0 ? ring.xyz[3 * ring.at(ring.size - 1) + k] : NaN;
      ctx.fillText(`${LABELS[k]} ${Number.isFinite(newest) ? newest.toFixed(1) : ""}`, 2 * dpr, top + strip / 2);
      if (ring.size - first < 2) continue;
      // the series, about one point per two pixel columns (each canvas call boxes its numbers)
      const sx = plotW / this.windowS;
      const sy = (strip - 4 * dpr) / (b - a);
      const stride = Math.max(1, Math.ceil((ring.size - first) / (plotW / 2)));
      ctx.strokeStyle = COLOURS[k];
      ctx.lineWidth = 1.5 * dpr;
      ctx.beginPath();
      for (let i = first; i < ring.size; i += stride) {
        const p = ring.at(i);
        const x = labelW + (ring.t[p] - tStart) * sx;
        const y = top + 2 * dpr + (b - ring.xyz[3 * p + k]) * sy;
        if (i === first) ctx.moveTo(x, y);
        else ctx.lineTo(x, y);
      }
      ctx.stroke();
    }
  }
}
