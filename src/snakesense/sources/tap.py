"""A source whose samples are also handed to taps: the publishers of raw samples (Zenoh, MCAP,
Foxglove; snakesense.live) see every batch the pipeline reads, unchanged and in order, without a
second reader on the bus or file.

A tap has ``on_samples(samples: list[Sample], clock_offset_s: float)``, called in the reading thread
(it must be quick: the publishers queue the list for their own thread) with the source's clock less
``time.monotonic()`` at the read (so that a sample's age can be told later on the samples' own clock:
a replay's times are the file's), and ``on_source_end()``, called once when the source has ended (a
replay is over).
"""

from __future__ import annotations

import time
from typing import Any, Iterable

from .base import Sample, Source


class TappedSource(Source):
    """``inner`` with every batch of ``read`` also given to each tap (module docstring)."""

    def __init__(self, inner: Source, taps: Iterable[Any]):  # noqa: D107 - no Source.__init__: all delegated
        self.inner = inner
        self.taps = list(taps)
        self._told_end = False

    @property
    def uri(self) -> str:  # type: ignore[override]
        return self.inner.uri

    @property
    def realtime(self) -> bool:  # type: ignore[override]
        return self.inner.realtime

    @property
    def ended(self) -> bool:  # type: ignore[override]
        return self.inner.ended

    @property
    def counters(self) -> dict[str, int]:
        return self.inner.counters

    @property
    def closed(self) -> bool:
        return self.inner.closed

    def read(self, timeout_s: float) -> list[Sample]:
        out = self.inner.read(timeout_s)
        if out:
            offset = self.inner.now_s() - time.monotonic()
            for tap in self.taps:
                tap.on_samples(out, offset)
        if self.inner.ended and not self._told_end:
            self._told_end = True
            for tap in self.taps:
                tap.on_source_end()
        return out

    def now_s(self) -> float:
        return self.inner.now_s()

    def wait(self, timeout_s: float) -> None:
        self.inner.wait(timeout_s)

    def close(self) -> None:
        self.inner.close()

    def __getattr__(self, name: str) -> Any:  # the inner source's own extras (bytes_read, ...)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __repr__(self) -> str:
        return f"<TappedSource {self.inner!r}>"
