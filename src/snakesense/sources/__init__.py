"""Where samples come from: the Source interface, the registry of sources by URI scheme, and
the frame assembler that turns asynchronous samples into frames of all n+1 orientations.

Every source is chosen by a URI-like string, the ``--source`` of the command line:

    can:INTERFACE:CHANNEL[@BITRATE]   python-can's Bus (socketcan, pcan, kvaser, slcan, virtual,
                                      udp_multicast, ...), e.g. can:socketcan:can0,
                                      can:pcan:PCAN_USBBUS1@1000000, can:virtual:bench
    serial:PORT[,PORT...]             one WT901 per serial port (snakesense.sources.serialport)
    replay:FILE                       a recording: a python-can log (.log candump -L, .asc, .blf,
                                      .trc), a WT901 byte capture (.wt901) or an angles CSV (.csv),
                                      in real time, or as fast as possible with ``fast=True``
    sim[:MOTION]                      the simulated WT901 network of the robot (snakesense.sim.source;
                                      MOTION: random, sweep, arbitrary, still or csv:FILE)
    zenoh:ROBOT                       a remote robot's raw samples over Zenoh (snakesense.sources.zenoh)

The registry (``SOURCES``) maps each scheme to the module and function that open it, imported
on first use the way python-can finds its interfaces: a source module imports the interface
(snakesense.sources.base), never this registry, and a new source is one line here.
"""

from __future__ import annotations

import importlib
from typing import Any

from ..model import Robot
from .assembler import DEFAULT_MAX_AGE_MS, Frame, FrameAssembler, SensorSummary, frames
from .base import (DEG_PER_LSB, DPS_PER_LSB, G_PER_LSB, KINDS, PACKET_KINDS, QUATERNION_PER_LSB, STATUS_CHECKSUM_ERRORS,
                   STATUS_NAMES, STATUS_RESYNC, STATUS_SENSOR_TIMEOUT, Sample, Source, SourceError, any_robot,
                   sensor_label)

# scheme -> (module, opener); an opener is open(uri, robot, *, fast=False, **opts) -> Source.
SOURCES: dict[str, tuple[str, str]] = {
    "can": ("snakesense.sources.can", "open_can_source"),
    "serial": ("snakesense.sources.serialport", "open_serial_source"),
    "replay": ("snakesense.sources.replay", "open_replay_source"),
    "sim": ("snakesense.sim.source", "open_sim_source"),
    "zenoh": ("snakesense.sources.zenoh", "open_zenoh_source"),
}
USAGE = "can:INTERFACE:CHANNEL[@BITRATE], serial:PORT[,PORT...], replay:FILE, sim[:MOTION] or zenoh:ROBOT"


def open_source(uri: str, robot: Robot, *, fast: bool = False, **opts: Any) -> Source:
    """Open a source by its URI (module docstring). Bad URIs raise SourceError (a ValueError).

    fast: replays and sim only, give the recording (or simulation) as fast as possible. opts: passed to
    the source (for can: to python-can's Bus, e.g. receive_own_messages=True).
    """
    if not isinstance(uri, str) or not uri:
        raise SourceError(f"source must be a non-empty string such as can:socketcan:can0, got {uri!r}")
    scheme, sep, _ = uri.partition(":")
    entry = SOURCES.get(scheme)
    if entry is None or (not sep and scheme != "sim"):
        raise SourceError(f"{uri!r}: unknown source; expected {USAGE}")
    module, opener = entry
    return getattr(importlib.import_module(module), opener)(uri, robot, fast=fast, **opts)


__all__ = ["DEFAULT_MAX_AGE_MS", "DEG_PER_LSB", "DPS_PER_LSB", "Frame", "FrameAssembler", "G_PER_LSB", "KINDS",
           "PACKET_KINDS", "QUATERNION_PER_LSB", "SOURCES", "STATUS_CHECKSUM_ERRORS", "STATUS_NAMES", "STATUS_RESYNC",
           "STATUS_SENSOR_TIMEOUT", "Sample", "SensorSummary", "Source", "SourceError", "any_robot", "frames",
           "open_source", "sensor_label"]
