// What the 3D pane shows, for the end-to-end test (viewer.e2e.mjs): ink in the page's own
// screenshot of the pane, and whether G and everything it can reach are in view.

const BACKGROUND = [0x16, 0x19, 0x1e]; // the scene's and the page's background (style.css)
const LEGEND_PX = 40; // the legend's line at the bottom of the pane is left out

/**
 * The fraction of the pane's pixels that differ from the background in a screenshot of the
 * page (what the user sees, after compositing: not the WebGL drawing buffer), decoded by the
 * page itself; and the pane's message, if one is shown.
 */
export async function paneInk(page) {
  const box = await page.locator("#view").boundingBox();
  const clip = { x: box.x, y: box.y, width: box.width, height: Math.max(1, box.height - LEGEND_PX) };
  const png = await page.screenshot({ clip });
  return page.evaluate(async ({ b64, bg }) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement("canvas");
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let ink = 0;
    for (let i = 0; i < d.length; i += 4)
      if (Math.max(Math.abs(d[i] - bg[0]), Math.abs(d[i + 1] - bg[1]), Math.abs(d[i + 2] - bg[2])) > 24) ink++;
    const st = document.getElementById("view-status");
    return { fraction: Math.round((ink / (c.width * c.height)) * 1e4) / 1e4, width: c.width, height: c.height, status: st && !st.hidden ? st.textContent : null };
  }, { b64: png.toString("base64"), bg: BACKGROUND });
}

/**
 * Whether the points at the robot's full length from P0 along +-x, +-y, +-z (the farthest G
 * can go) and G itself, sampled for `seconds`, are inside the view (normalised device
 * coordinates within -1..1). The worst coordinate of each is returned.
 */
export async function reachInView(page, seconds) {
  return page.evaluate(async (ms) => {
    const v = window.snakesenseViewer;
    if (typeof v.project !== "function") return { ok: false, error: "the viewer has no project()" };
    const robot = await (await fetch(`api/robot${location.search}`)).json();
    let reach = Math.hypot(...robot.tool.xyz_mm);
    for (let j = 0; j < robot.modules; j++) reach += robot.d1_mm[j] + robot.d2_mm[j];
    const worst = (p) => { const q = v.project(p); return Math.max(Math.abs(q[0]), Math.abs(q[1])); };
    let reachWorst = 0;
    for (let k = 0; k < 3; k++) for (const sign of [1, -1]) {
      const p = [0, 0, 0];
      p[k] = sign * reach;
      reachWorst = Math.max(reachWorst, worst(p));
    }
    let gWorst = 0, samples = 0;
    const end = performance.now() + ms;
    while (performance.now() < end || samples === 0) {
      const d = document.getElementById("g-pose").dataset;
      const g = [Number(d.gXMm), Number(d.gYMm), Number(d.gZMm)];
      if (g.every(Number.isFinite)) {
        gWorst = Math.max(gWorst, worst(g));
        samples++;
      }
      await new Promise((r) => setTimeout(r, 50));
    }
    const r3 = (x) => Math.round(x * 1000) / 1000;
    return { ok: reachWorst <= 1 && gWorst <= 1, reach_mm: r3(reach), reach_worst_ndc: r3(reachWorst), g_worst_ndc: r3(gWorst), g_samples: samples };
  }, seconds * 1000);
}
