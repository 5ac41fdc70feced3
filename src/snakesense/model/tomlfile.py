"""Reading the TOML files of the model (robot files, calibration files): every problem of the file
itself (missing, a directory, unreadable, bad TOML, not UTF-8) as one error class naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: str | Path, kind: str, error: type[ValueError]) -> dict[str, Any]:
    """The parsed contents of ``path``; ``error`` (naming the file and ``kind``, e.g. "robot file") if unreadable."""
    source = str(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise error(f"{source}: {kind} not found") from None
    except IsADirectoryError:
        raise error(f"{source}: is a directory, not a {kind}") from None
    except OSError as e:
        raise error(f"{source}: cannot read {kind}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise error(f"{source}: TOML syntax error: {e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{source}: not UTF-8 text (byte {e.start})") from None
