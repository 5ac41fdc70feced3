// Where the camera goes: far enough that everything G can reach stays in view.
// G can reach at most the robot's full length from P0 in any direction (the straight robot:
// every d1 + d2 and the tool's offset), so the view fits the sphere of that radius about P0,
// whatever the shape; the robot then never leaves the view as it moves (issue: the 10-module
// demo ran off the top of a view framed on its first shape).

import { straightLengthMm } from "./kinematics";
import type { RobotInfo } from "./protocol";

/** The sphere about P0 that holds every point of the robot and G in any shape (mm). */
export function reachRadiusMm(robot: Pick<RobotInfo, "d1_mm" | "d2_mm" | "tool">): number {
  return straightLengthMm(robot.d1_mm, robot.d2_mm, robot.tool.xyz_mm);
}

/**
 * Distance from a sphere's centre at which a perspective camera (vertical field of view fovDeg,
 * aspect width / height) sees the whole sphere, with `margin` (1.05: 5 % to spare) around it.
 * The sphere subtends asin(r / d) from the camera; it must fit the narrower half-angle.
 */
export function fitDistance(radius: number, fovDeg: number, aspect: number, margin = 1.05): number {
  const halfV = (fovDeg * Math.PI) / 360;
  const halfH = Math.atan(Math.tan(halfV) * aspect);
  return (margin * radius) / Math.sin(Math.min(halfV, halfH));
}
