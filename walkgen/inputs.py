"""Reading the TOML files a user writes (walk descriptions, sweep files), with one error each.

Every problem is a :class:`~walkgen.errors.ConfigError` naming the file: missing, unreadable,
not valid TOML (with the parser's line and column).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

from walkgen.errors import ConfigError


def read_toml(path: str | os.PathLike, what: str) -> dict:
    """The TOML file at ``path`` as a dict; ``what`` names it in messages ("walk description")."""
    if isinstance(path, str) and not path:  # Path("") is ".", the current folder: "cannot read '.'"
        raise ConfigError(f"{what}: the path is empty ('')")
    if "\x00" in os.fspath(path):  # (open() raised ValueError: embedded null byte)
        raise ConfigError(f"{what} {os.fspath(path)!r}: a path cannot hold a NUL character ('\\x00')")
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {what} {str(path)!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(path)!r} is not valid TOML: {exc}") from None


def check_table(item, valid, where: str, kind: type = Mapping) -> None:
    """Raise :class:`~walkgen.errors.ConfigError` unless ``item`` is a table (a ``kind``) whose keys
    are all in ``valid``: ``"WHERE must be a table with keys a, b, got ..."`` or the unknown-key
    message of :func:`refuse_unknown_keys`; the check of each table of a ``[[...]]`` list."""
    if not isinstance(item, kind):
        raise ConfigError(f"{where} must be a table with keys {', '.join(valid)}, got {item!r}")
    refuse_unknown_keys(item, valid, where)


def refuse_unknown_keys(data, valid, where: str) -> None:
    """Raise :class:`~walkgen.errors.ConfigError` ``"WHERE: unknown key 'x'; valid keys: a, b"`` if
    ``data`` has a key not in ``valid``."""
    unknown = unknown_keys(data, valid)
    if unknown:
        raise ConfigError(f"{where}: {unknown}; valid keys: {', '.join(valid)}")


def unknown_keys(data, valid, name=repr) -> str | None:
    """``"unknown key 'x'"`` / ``"unknown keys 'x', 'y'"`` for the keys of ``data`` not in ``valid``
    (each shown by ``name``), or None: the first half of every unknown-key message, which goes on
    to list the valid keys where they are. Keys of mixed kinds (a mapping given through the API can
    hold 1 and 'x') are ordered by their text: sorting them as they are raised TypeError."""
    unknown = sorted(set(data) - set(valid), key=str)
    if not unknown:
        return None
    return f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(name(k) for k in unknown)}"



def finite_number(value, kinds: tuple = (int, float)) -> bool:
    """Whether ``value`` is a number of one of ``kinds`` (never a bool) whose value is finite: the
    check of every number a user gives. An int too large for a float is not (``math.isfinite``
    raises OverflowError on it: a dict or a call can hold one, a TOML file cannot)."""
    if isinstance(value, bool) or not isinstance(value, kinds):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def checked_number(value, where: str, positive: bool = False, unit: str = "") -> float:
    """``value`` as a float if it is a finite number (:func:`finite_number`), and above 0 if
    ``positive``; else a ConfigError naming ``where`` (and the ``unit`` a positive value is in)."""
    if not finite_number(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise ConfigError(f"{where} must be positive{f' [{unit}]' if unit else ''}, got {value!r}")
    return float(value)


def real_array(value) -> np.ndarray | None:
    """``value`` (an array, a list, a tuple) as an array of floats, or None if it is not one of real
    numbers: text (which numpy would parse: ``"0.1"``), bools, complex numbers (numpy's cast dropped
    their imaginary part with a ComplexWarning), a ragged list, an int past the floats."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        return None
    if raw.dtype.kind not in "iufO":  # (O: a list of ints past the floats, or of objects: each cast below)
        return None
    try:
        return raw.astype(float)
    except (TypeError, ValueError, OverflowError):
        return None


def describe(value, limit: int = 60) -> str:
    """``value`` in a message: an array by its shape and dtype, anything else by its repr, cut at ``limit``."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} of {value.dtype}"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
