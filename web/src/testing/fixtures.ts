// Test fixtures: API v1 documents as the server writes them (docs/api.md).

// As server.robot_description writes it (extra keys are allowed).
export const ROBOT = {
  api_version: 1,
  name: "python-n4",
  modules: 2,
  d1_mm: [25, 25],
  d2_mm: [25, 30],
  joint_order: "yx",
  joint_limit_deg: 90,
  tool: { xyz_mm: [0, 0, 40], rpy_deg: [0, 0, 0] },
  sensors: [
    { platform: 0, node: 0, port: null, can_id: null, rpy_deg: [0, 0, 0] },
    { platform: 1, node: 1, port: null, can_id: null, rpy_deg: [0, 0, 0] },
    { platform: 2, node: null, port: "/dev/ttyUSB2", can_id: null, rpy_deg: [0, 0, 180] },
  ],
  rate_hz: 100,
  max_age_ms: 50,
};

export function frameJson(seq = 7): Record<string, unknown> {
  return {
    t_s: 8431.23,
    run_s: 1.23,
    seq,
    joints_deg: [[1.5, -2.25], [0, 3]],
    platforms: [
      { xyz_mm: [0.5, -1, 49.9], rpy_deg: [1, 2, 3] },
      { xyz_mm: [1, -2, 104.8], rpy_deg: [4, 5, 6] },
    ],
    g: { xyz_mm: [1.25, -2.5, 144.75], rpy_deg: [7, 8, 9] },
    sensors: [
      { platform: 0, age_ms: 1.5, status: "ok", twist_deg: null },
      { platform: 1, age_ms: 12, status: "stale", twist_deg: 0.3 },
      { platform: 2, age_ms: 2, status: "ok", twist_deg: -6 },
    ],
    latency_ms: 0.42,
    degraded: true,
    paused: false,
    recording: false,
  };
}

/** The same frame as the chain estimator sends it (docs/api.md): residuals, flags, the chain object. */
export function chainFrameJson(seq = 7): Record<string, unknown> {
  const j = frameJson(seq);
  const residuals = [0.4, null, 12.5];
  (j.sensors as Record<string, unknown>[]).forEach((s, i) => {
    s.heading_residual_deg = residuals[i];
    s.distrusted = i === 2;
  });
  j.chain = { iterations: 4, converged: true, cost: 3.25, at_limit: 0, unobservable: [2] };
  return j;
}
