"""The reference-pose calibration of a running pipeline (the viewer's Calibrate button, the
``calibrate`` control message of docs/api.md): hold the robot still in the reference pose,
frames are collected for ``seconds``, the stillness is checked, the mountings are measured, the
file is written and the calibrated robot is handed back for the pipeline to use at once.

    calibrating = LiveCalibration(robot, seconds=3.0, rate_hz=100.0)
    for frame in frames:                      # in the pipeline's thread, one call per cycle
        if calibrating.add(frame):            # True once enough frames are in
            outcome = calibrating.finish(directory)   # -> LiveOutcome (reply, robot or None)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..model import Robot
from ..model.rotations import matrix_from_euler_deg
from . import write_calibration
from .recording import Recording
from .reference import HEADING_SPREAD_MAX_DEG, TILT_SPREAD_MAX_DEG, reference_pose

DEFAULT_SECONDS = 3.0
SECONDS_RANGE = (0.5, 60.0)


@dataclass
class LiveOutcome:
    """The control message's reply and, when it succeeded, the calibrated robot and the file."""

    reply: dict[str, Any]
    robot: Robot | None = None
    path: Path | None = None


class LiveCalibration:
    """Collects ``seconds`` of frames and calibrates from them. A missing sensor ends it at once; a
    sensor stale in more than 10 % of the frames fails it at the end (like a file's)."""

    def __init__(self, robot: Robot, seconds: float = DEFAULT_SECONDS, rate_hz: float = 100.0, *,
                 level_base: bool = False, source: str = "live"):
        lo, hi = SECONDS_RANGE
        if not (isinstance(seconds, (int, float)) and not isinstance(seconds, bool) and lo <= seconds <= hi):
            raise ValueError(f"calibrate: seconds must be a number in {lo:g}..{hi:g}, got {seconds!r}")
        self.robot = robot
        self.seconds = float(seconds)
        self.level_base = bool(level_base)
        self.source = source
        self.frames_needed = max(2, int(round(self.seconds * rate_hz)))
        self._t = np.empty(self.frames_needed)
        self._euler = np.empty((self.frames_needed, robot.sensor_count, 3))
        self._stale = np.zeros((self.frames_needed, robot.sensor_count), dtype=bool)
        self.count = 0
        self.error: str | None = None
        self.started_s = time.monotonic()

    @property
    def progress(self) -> dict[str, Any]:
        """The frames' ``calibration`` field while collecting: state, done_s, total_s."""
        return {"state": "hold still", "done_s": round(self.count / self.frames_needed * self.seconds, 3),
                "total_s": self.seconds}

    def add(self, frame: Any) -> bool:
        """Take a frame; True when the collection is complete (or failed: ``error``)."""
        if self.error is not None:
            return True
        missing = [f"P{p}" for p, s in enumerate(frame.state) if s == "missing"]
        if missing:
            self.error = f"sensor {', '.join(missing)} missing during the calibration: every sensor must be heard"
            return True
        self._t[self.count] = frame.t_s
        self._euler[self.count] = frame.euler_deg
        self._stale[self.count] = [s != "ok" for s in frame.state]
        self.count += 1
        return self.count >= self.frames_needed

    def finish(self, directory: str | Path, stamp: str | None = None) -> LiveOutcome:
        """Check, calibrate, write ``directory/calibration-STAMP.toml``; the reply and the new robot."""
        if self.error is not None:
            return LiveOutcome({"ok": False, "error": self.error})
        t = self._t[: self.count]
        euler = self._euler[: self.count].copy()
        rec = Recording(t - t[0], matrix_from_euler_deg(euler), euler, self._stale[: self.count].copy(), self.source)
        try:
            cal = reference_pose(self.robot, rec, level_base=self.level_base, input_name=self.source,
                                 max_tilt_spread_deg=TILT_SPREAD_MAX_DEG, max_heading_spread_deg=HEADING_SPREAD_MAX_DEG)
        except ValueError as e:  # StillnessError, a stale sensor
            return LiveOutcome({"ok": False, "error": str(e).replace(f"{self.source}: ", "", 1)})
        stamp = stamp or time.strftime("%Y%m%d-%H%M%S")
        path = Path(directory) / f"calibration-{stamp}.toml"
        k = 1
        while path.exists():
            k += 1
            path = Path(directory) / f"calibration-{stamp}-{k}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_calibration(cal, path)
        twist = {k: [j.values.get(f"twist_rms_{k}_deg") for j in cal.joints] for k in ("before", "after")}
        reply = {"ok": True, "file": str(path.resolve()), "frames": cal.frames, "seconds": self.seconds,
                 "base": cal.base,
                 "twist_before_deg": [j.values.get("twist_mean_before_deg") for j in cal.joints],
                 "twist_after_deg": [j.values.get("twist_mean_after_deg") for j in cal.joints],
                 "twist_rms_before_deg": twist["before"], "twist_rms_after_deg": twist["after"],
                 "sensors": [{"platform": s.platform, "rpy_deg": list(s.rpy_deg), "change_deg": s.change_deg,
                              "tilt_spread_deg": s.residuals.get("tilt_spread_deg"),
                              "heading_spread_deg": s.residuals.get("heading_spread_deg")} for s in cal.sensors]}
        return LiveOutcome(reply, self.robot.with_calibration(cal), path)


__all__ = ["DEFAULT_SECONDS", "LiveCalibration", "LiveOutcome", "SECONDS_RANGE"]
