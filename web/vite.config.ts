// Builds the viewer into the Python package's static files, served by `snakesense run`
// (src/snakesense/live/static/ is git-ignored: the bundle is a build output, never committed).
import { fileURLToPath } from "node:url";
import { defineConfig } from "vitest/config";

export default defineConfig({
  base: "./", // relative asset URLs: the page works under any mount point of the server
  build: {
    outDir: fileURLToPath(new URL("../src/snakesense/live/static/", import.meta.url)),
    emptyOutDir: true, // the directory belongs to this build only
    target: "es2022",
    chunkSizeWarningLimit: 1024, // three.js is one ~600 kB chunk; nothing to split for a local tool
  },
  server: {
    // `npm run dev` against a running `snakesense run` (or e2e/mock_server.mjs) on :8080
    proxy: {
      "/api": "http://127.0.0.1:8080",
      "/ws": { target: "ws://127.0.0.1:8080", ws: true },
    },
  },
  test: {
    include: ["src/**/*.test.ts"],
    environment: "node",
  },
});
