"""The frame document: the JSON of one computed frame, as ``/api/frame`` serves it (docs/api.md),
the Zenoh key ``snakesense/ROBOT/shape`` carries it and MCAP's ``/snakesense/shape`` logs it
(docs/distributed.md, docs/formats.md). One encoder writes the same bytes for all three.

``FRAME_SCHEMA`` is its JSON Schema (draft 2020-12), named ``FRAME_SCHEMA_NAME`` in MCAP and in
the Zenoh encoding ``application/json;snakesense.Frame/1``; the version is ``FRAME_VERSION`` (the
API's version: it changes when a field changes meaning or goes away).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Sequence

import numpy as np

from .. import _core
from ..model import Shape

FRAME_VERSION = 1
FRAME_SCHEMA_NAME = "snakesense.Frame"
FRAME_ENCODING = f"application/json;{FRAME_SCHEMA_NAME}/{FRAME_VERSION}"  # the Zenoh encoding of a frame
_NON_FINITE = re.compile(rb"-?Infinity|NaN")


def frame_message(result: Any, paused: bool = False) -> dict:
    """The frame document of one pipeline Result (snakesense.live.pipeline) as a dict: the reference
    definition of what FrameEncoder writes. NaN stays NaN here (``encode_frame`` writes null).
    With the chain estimator's health (``result.health``) each sensor also has
    ``heading_residual_deg`` and ``distrusted``, and the frame a ``chain`` object (docs/api.md)."""
    frame, shape, health = result.frame, result.shape, result.health
    xyz = np.round(shape.xyz_mm, 6).tolist()
    rpy = np.round(shape.rpy_deg, 6).tolist()
    twist = [None] + np.round(shape.twist_deg, 6).tolist()
    age = np.round(frame.age_ms, 6).tolist()
    sensors = [{"platform": i, "age_ms": a, "status": st, "twist_deg": tw}
               for i, (a, st, tw) in enumerate(zip(age, frame.state, twist))]
    message = {
        "t_s": round(frame.t_s, 6),
        "run_s": round(result.run_s, 6),
        "seq": frame.seq,
        "joints_deg": np.round(shape.joint_deg, 6).tolist(),
        "platforms": [{"xyz_mm": p, "rpy_deg": r} for p, r in zip(xyz[:-1], rpy[:-1])],
        "g": {"xyz_mm": xyz[-1], "rpy_deg": rpy[-1]},
        "sensors": sensors,
    }
    if health is not None:
        for sensor, residual, distrusted in zip(sensors, np.round(health.heading_residual_deg, 6).tolist(),
                                                health.distrusted.tolist()):
            sensor.update(heading_residual_deg=residual, distrusted=distrusted)
        message["chain"] = {"iterations": int(health.iterations), "converged": bool(health.converged),
                            "cost": round(float(health.cost), 6), "at_limit": int(health.at_limit_count),
                            "unobservable": (np.flatnonzero(health.unobservable) + 1).tolist()}
    message.update(latency_ms=round(result.latency_ms, 6), degraded=frame.degraded, paused=paused,
                   recording=result.recording)
    if getattr(result, "calibration", None) is not None:  # a live calibration's progress
        message["calibration"] = dict(result.calibration)
    return message


def encode_frame(message: dict) -> bytes:
    """Compact UTF-8 JSON of a frame message, NaN written as null (a frame has no free text)."""
    data = json.dumps(message, separators=(",", ":")).encode()
    if b"NaN" in data or b"Infinity" in data:
        data = _NON_FINITE.sub(b"null", data)
    return data


class FrameEncoder:
    """The JSON bytes of frame messages (the document of ``frame_message``), fast: the numbers
    of a frame are formatted in one call of the core's formatter (6 decimals, correctly
    rounded) into a template made once for the robot's size (and once more for frames with the
    chain estimator's health). About ten times faster than json.dumps of the dict, which matters
    at 100 Hz in the pipeline's thread.
    """

    _STATUS = {"ok": b'"ok"', "stale": b'"stale"', "missing": b'"missing"'}
    _BOOL = (b"false", b"true")

    def __init__(self, modules: int):
        n, b = modules, modules + 1
        self.modules = n
        # the numbers in template order: t_s, run_s, joints, poses of P1..Pn and G, then ages, twists, the
        # chain's heading residuals and cost (used with its health only), latency
        self._values = np.empty((1, 2 + 2 * n + 6 * b + b + n + b + 1 + 1))
        self._joints = self._values[0, 2:2 + 2 * n]
        poses = self._values[0, 2 + 2 * n:2 + 2 * n + 6 * b].reshape(b, 6)
        self._xyz, self._rpy = poses[:, :3], poses[:, 3:]
        start = 2 + 2 * n + 6 * b
        self._age = self._values[0, start:start + b]
        self._twist = self._values[0, start + b:start + b + n]
        self._residual = self._values[0, start + b + n:start + 2 * b + n]
        self._numbers_before_sensors = start
        self._residual[:] = np.nan  # formatted but not written without the chain's health
        self._values[0, -2] = np.nan
        self._templates = {False: self._make_template(False), True: self._make_template(True)}

    def _make_template(self, chain: bool) -> bytes:
        n, b = self.modules, self.modules + 1
        pose = '{"xyz_mm":[%b,%b,%b],"rpy_deg":[%b,%b,%b]}'
        extra = ',"heading_residual_deg":%b,"distrusted":%b' if chain else ""
        sensors = ['{"platform":0,"age_ms":%b,"status":%b,"twist_deg":null' + extra + '}'] + [
            f'{{"platform":{i},"age_ms":%b,"status":%b,"twist_deg":%b{extra}}}' for i in range(1, b)]
        summary = (',"chain":{"iterations":%d,"converged":%b,"cost":%b,"at_limit":%d,"unobservable":[%b]}'
                   if chain else "")
        return ('{"t_s":%b,"run_s":%b,"seq":%d,"joints_deg":[' + ",".join(["[%b,%b]"] * n) + '],"platforms":['
                + ",".join([pose] * n) + '],"g":' + pose + ',"sensors":[' + ",".join(sensors) + "]" + summary
                + ',"latency_ms":%b,"degraded":%b,"paused":%b,"recording":%b}').encode()

    def encode(self, result: Any) -> bytes:
        """The frame message of a pipeline Result (``"paused": false``) as JSON bytes."""
        frame = result.frame
        return self.encode_parts(frame.t_s, frame.seq, result.shape, frame.age_ms, frame.state, result.latency_ms,
                                 frame.degraded, result.recording, run_s=result.run_s, health=result.health,
                                 calibration=result.calibration)

    def encode_parts(self, t_s: float, seq: int, shape: Shape, age_ms: Any, state: Sequence[str],
                     latency_ms: float, degraded: bool, recording: bool = False, *, run_s: float = math.nan,
                     health: Any = None, calibration: dict | None = None) -> bytes:
        """The frame message from its parts (a file's frames have no pipeline Result; a background
        output has a copy of one): ``age_ms`` (n+1,) ms or NaN, ``state`` one of "ok", "stale",
        "missing" per sensor, ``health`` the chain estimator's ChainHealth of the frame (or an object
        with its fields) or None, ``calibration`` a live calibration's progress or None."""
        chain = health is not None
        v = self._values
        v[0, 0] = t_s
        v[0, 1] = run_s
        self._joints[:] = shape.joint_deg.reshape(-1)
        self._xyz[:] = shape.xyz_mm
        self._rpy[:] = shape.rpy_deg
        self._age[:] = age_ms
        self._twist[:] = shape.twist_deg
        if chain:
            self._residual[:] = health.heading_residual_deg
            v[0, -2] = health.cost
        v[0, -1] = latency_ms
        line = _core.format_rows(v, 6, True)[:-1]
        if b"n" in line:  # nan, -nan, inf, -inf: null
            line = line.replace(b"-nan", b"null").replace(b"nan", b"null").replace(b"-inf", b"null") \
                .replace(b"inf", b"null")
        fields = line.split(b",")
        k, n = self._numbers_before_sensors, self.modules
        args: list[Any] = [fields[0], fields[1], seq, *fields[2:k]]
        ages, twists = fields[k:k + n + 1], fields[k + n + 1:k + 2 * n + 1]
        status, yes = self._STATUS, self._BOOL
        if chain:
            residuals = fields[k + 2 * n + 1:k + 3 * n + 2]
            distrusted = health.distrusted.tolist()
            args += (ages[0], status[state[0]], residuals[0], yes[distrusted[0]])
            for i in range(1, n + 1):
                args += (ages[i], status[state[i]], twists[i - 1], residuals[i], yes[distrusted[i]])
            unobservable = ",".join(str(j + 1) for j in np.flatnonzero(health.unobservable)).encode()
            args += (int(health.iterations), yes[bool(health.converged)], fields[-2], int(health.at_limit_count),
                     unobservable)
        else:
            args += (ages[0], status[state[0]])
            for i in range(1, n + 1):
                args += (ages[i], status[state[i]], twists[i - 1])
        args += (fields[-1], yes[bool(degraded)], b"false", yes[bool(recording)])
        data = self._templates[chain] % tuple(args)
        if calibration is not None:  # a live calibration's progress
            data = data[:-1] + b',"calibration":' + json.dumps(calibration, separators=(",", ":"),
                                                               allow_nan=False).encode() + b"}"
        return data


def paused_copy(data: bytes) -> bytes:
    """The same frame message with ``"paused": true``."""
    return data.replace(b'"paused":false', b'"paused":true', 1)


# ---- the JSON Schema of the frame document ----

_NUMBER_OR_NULL = {"type": ["number", "null"]}
_VEC3 = {"type": "array", "items": _NUMBER_OR_NULL, "minItems": 3, "maxItems": 3}
_POSE = {"type": "object", "required": ["xyz_mm", "rpy_deg"], "additionalProperties": False,
         "properties": {"xyz_mm": {**_VEC3, "description": "position in P0, mm"},
                        "rpy_deg": {**_VEC3, "description": "ZYX roll, pitch, yaw in P0, degrees"}}}

FRAME_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": f"{FRAME_SCHEMA_NAME}/{FRAME_VERSION}",
    "title": FRAME_SCHEMA_NAME,
    "description": "One computed frame of a snakesense robot (docs/api.md, GET /api/frame): joint angles, "
                   "poses of P1..Pn and G in the base platform P0, sensor health. Units are in the names.",
    "type": "object",
    "required": ["t_s", "seq", "joints_deg", "platforms", "g", "sensors", "latency_ms", "degraded", "paused",
                 "recording"],
    "additionalProperties": True,  # new fields may appear within a version; clients ignore them
    "properties": {
        "t_s": {"type": "number", "description": "the frame's time on the source's clock, s"},
        "run_s": {**_NUMBER_OR_NULL, "description": "time since the run started, s"},
        "seq": {"type": "integer", "minimum": 0, "description": "frames counted from 0 in the order built"},
        "joints_deg": {"type": "array", "description": "[theta_x, theta_y] of joints 1..n, degrees",
                       "items": {"type": "array", "items": _NUMBER_OR_NULL, "minItems": 2, "maxItems": 2}},
        "platforms": {"type": "array", "items": _POSE, "description": "P1..Pn"},
        "g": {**_POSE, "description": "the end-effector point G"},
        "sensors": {"type": "array", "items": {
            "type": "object", "required": ["platform", "age_ms", "status", "twist_deg"], "additionalProperties": False,
            "properties": {"platform": {"type": "integer", "minimum": 0},
                           "age_ms": {**_NUMBER_OR_NULL, "description": "time since the latest orientation, ms"},
                           "status": {"enum": ["ok", "stale", "missing"]},
                           "twist_deg": {**_NUMBER_OR_NULL, "description": "twist residual of joint i, degrees"},
                           "heading_residual_deg": {**_NUMBER_OR_NULL, "description": "chain estimator: measured "
                                                    "minus fitted heading of sensor i, degrees"},
                           "distrusted": {"type": "boolean", "description": "chain estimator: sensor i's heading "
                                                                            "is not believed"}}}},
        "chain": {"type": "object", "description": "the chain estimator's health of the frame (docs/estimators.md)",
                  "required": ["iterations", "converged", "cost", "at_limit", "unobservable"],
                  "properties": {"iterations": {"type": "integer", "minimum": 0}, "converged": {"type": "boolean"},
                                 "cost": _NUMBER_OR_NULL, "at_limit": {"type": "integer", "minimum": 0},
                                 "unobservable": {"type": "array", "items": {"type": "integer", "minimum": 1}}}},
        "calibration": {"type": "object", "description": "while a live calibration collects frames: its progress",
                        "required": ["state", "done_s", "total_s"],
                        "properties": {"state": {"type": "string"}, "done_s": {"type": "number"},
                                       "total_s": {"type": "number"}}},
        "latency_ms": {**_NUMBER_OR_NULL, "description": "newest sample's arrival -> result ready, ms"},
        "degraded": {"type": "boolean"},
        "paused": {"type": "boolean"},
        "recording": {"type": "boolean"},
    },
}


def frame_schema_json() -> bytes:
    """FRAME_SCHEMA as compact JSON bytes (the MCAP schema record's data)."""
    return json.dumps(FRAME_SCHEMA, separators=(",", ":")).encode()


__all__ = ["FRAME_ENCODING", "FRAME_SCHEMA", "FRAME_SCHEMA_NAME", "FRAME_VERSION", "FrameEncoder", "encode_frame",
           "frame_message", "frame_schema_json", "paused_copy"]
