"""Files that appear whole or not at all: written to a temporary name, renamed when complete; and
``WriteBehind``, a file written by a thread of its own while the caller goes on."""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO, Any, Iterator


@contextlib.contextmanager
def atomic_output(path: str | Path, mode: str = "wb", encoding: str | None = None) -> Iterator[IO]:
    """Open a temporary file next to ``path`` for writing; on success it replaces ``path``.

    On any exception (including KeyboardInterrupt) the temporary file is removed and
    ``path`` is left untouched. ``mode`` is "wb" or "w" (text, UTF-8 unless ``encoding``).
    """
    if mode not in ("wb", "w"):
        raise ValueError(f'mode must be "wb" or "w", got {mode!r}')
    target = Path(path)
    if target.is_dir():
        raise IsADirectoryError(21, "Is a directory", str(path))
    temp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # permissions as the umask says
    except OSError as e:
        raise OSError(e.errno, e.strerror, str(path)) from None
    try:
        with open(fd, mode, encoding=(encoding or "utf-8") if mode == "w" else None) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temp)
        raise


class WriteBehind:
    """A binary file written by a thread of its own, so that the disk works while the caller computes.

    ``write(data)`` queues bytes (they are copied when needed: ``bytes`` are kept as they are);
    ``write_views(parts)`` queues buffers that the caller keeps unchanged until the returned event is
    set (the formatter's buffers of snakesense.io.csv.ShapeWriter). Every ``WRITEBACK_BYTES`` the
    kernel is asked to start writing what has been written (posix_fadvise DONTNEED: writeback, no
    page cache kept), so that the final fsync has little left to do. ``close()`` waits for all of
    it and re-raises an error of the thread (also raised by the next ``write``); the file itself is
    the caller's (not closed here). Used as a context manager it closes on leaving, or on an error
    stops without writing what is still queued.
    """

    WRITEBACK_BYTES = 32 << 20
    QUEUED = 4  # writes waiting at most; write() blocks beyond that

    def __init__(self, file: IO[bytes]):
        import queue
        import threading

        self.file = file
        self._queue: "queue.Queue[Any]" = queue.Queue(self.QUEUED)
        self._error: BaseException | None = None
        self._stopped = False
        try:
            self._fd = file.fileno()
        except (AttributeError, OSError, ValueError):
            self._fd = None
        self._thread = threading.Thread(target=self._run, name="snakesense-write-behind", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        written = advised = 0
        while True:
            item = self._queue.get()
            if item is None:
                return
            parts, done = item
            try:
                if self._error is None and not self._stopped:
                    for part in parts:
                        self.file.write(part)
                        written += len(part)
                    if self._fd is not None and written - advised >= self.WRITEBACK_BYTES and hasattr(os, "posix_fadvise"):
                        self.file.flush()
                        os.posix_fadvise(self._fd, advised, written - advised, os.POSIX_FADV_DONTNEED)
                        advised = written
            except BaseException as e:  # noqa: BLE001 - handed to the caller
                self._error = e
            finally:
                if done is not None:
                    done.set()

    def _check(self) -> None:
        if self._error is not None:
            raise self._error
        if self._stopped:
            raise ValueError("write to a closed WriteBehind")

    def write(self, data: Any) -> int:
        self._check()
        if not isinstance(data, bytes):
            data = bytes(data)
        self._queue.put(((data,), None))
        return len(data)

    def write_views(self, parts: Any) -> Any:
        """Queue buffers written in order; returns an event set once they are written (or failed)."""
        import threading

        self._check()
        done = threading.Event()
        self._queue.put((tuple(parts), done))
        return done

    def close(self) -> None:
        """Wait until everything queued is written; raises the thread's error, if any."""
        if not self._stopped:
            self._queue.put(None)
            self._thread.join()
            self._stopped = True
        if self._error is not None:
            raise self._error

    def abandon(self) -> None:
        """Stop without writing what is still queued (the output is being thrown away)."""
        if not self._stopped:
            self._stopped = True
            self._queue.put(None)
            self._thread.join()

    def __enter__(self) -> "WriteBehind":
        return self

    def __exit__(self, kind: Any, *exc: Any) -> None:
        if kind is None:
            self.close()
        else:
            self.abandon()
