// Headless Chromium for the end-to-end test and the screenshots: Debian's /usr/bin/chromium
// driven by playwright-core (no browser download), a new empty profile per run, and the
// switches that keep it off the network (a closed network otherwise fills the log with
// refused connections). WebGL runs on SwiftShader (software), not a GPU.

import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

export const CHROMIUM = process.env.SNAKESENSE_CHROMIUM ?? "/usr/bin/chromium";

export const CHROMIUM_ARGS = [
  "--headless",
  "--no-sandbox",
  "--disable-gpu",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
  "--disable-default-apps",
  "--disable-extensions",
  // WebGL without a GPU: ANGLE on SwiftShader (Chromium no longer falls back to it by itself)
  "--use-angle=swiftshader",
  "--enable-unsafe-swiftshader",
];

// A browser that cannot start WebGL at all: no GPU and no software rasteriser either.
export const NO_WEBGL_ARGS = CHROMIUM_ARGS.filter((a) => !/swiftshader/.test(a)).concat(["--disable-software-rasterizer"]);

/** Open a browser context (webgl false: one that cannot start WebGL; extraArgs: more switches); close()
 * also deletes its profile. */
export async function openBrowser({ width = 1400, height = 860, webgl = true, extraArgs = [] } = {}) {
  const profile = mkdtempSync(join(tmpdir(), "snakesense-chromium-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: (webgl ? CHROMIUM_ARGS : NO_WEBGL_ARGS).concat(extraArgs),
    viewport: { width, height },
    deviceScaleFactor: 1,
  });
  return {
    context,
    async close() {
      try {
        await context.close();
      } finally {
        rmSync(profile, { recursive: true, force: true });
      }
    },
  };
}

/** Run `body` with an open browser, then close it and print "RESULT " + JSON of `result` (ok: whether
 * body finished; error: why not) as the last line; the exit status says the same. */
export async function reportRun(browser, result, body) {
  try {
    await body();
    result.ok = true;
  } catch (e) {
    result.error = e.message;
  } finally {
    await browser.close();
    console.log("RESULT " + JSON.stringify(result));
    process.exitCode = result.ok ? 0 : 1;
  }
}
