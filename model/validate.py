"""Input checks shared by the geometry, load and scenario readers (messages name the field)."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np


def number(x, where: str, error: type[Exception] = ValueError) -> float:
    """A finite real number (not a bool, not a string), or ``error`` naming ``where``."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise error(f"{where}: expected a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise error(f"{where}: must be finite, got {x!r}")
    return v


def table_keys(table, allowed: set[str], required: set[str], where: str,
               error: type[Exception] = ValueError) -> dict:
    """A TOML table with no unknown and no missing keys, or ``error`` naming the table and the keys."""
    if not isinstance(table, dict):
        raise error(f"{where}: expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise error(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}")
    missing = sorted(required - set(table))
    if missing:
        raise error(f"{where}: missing required key(s) {', '.join(missing)}")
    return table


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict:
    """Parse a TOML file, or ``error`` saying that the ``what`` file is missing or not valid TOML."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} file {str(path)!r} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML ({e})") from None
