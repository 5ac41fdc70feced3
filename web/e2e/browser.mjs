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

/** Open a browser context; close() also deletes its profile. */
export async function openBrowser({ width = 1400, height = 860 } = {}) {
  const profile = mkdtempSync(join(tmpdir(), "snakesense-chromium-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: CHROMIUM_ARGS,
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
