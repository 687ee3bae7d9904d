"""Argument validation shared by the physics modules.

Each helper raises :class:`ValueError` whose message names the parameter, echoes
the value and says what is allowed, in the style of SciPy's messages.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np


def number(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not an int or float.

    Stricter than :func:`positive` (which converts anything ``float`` takes): for values
    read from files (TOML), where ``"3"`` or ``true`` is a mistake to report, not convert.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def positive(
    name: str, value: Any, *, allow_zero: bool = False, unit: str = "",
    error: type[ValueError] = ValueError,
) -> float:
    """Return ``value`` as a float, or raise if it is not finite and > 0 (or ≥ 0).

    Parameters
    ----------
    name : str
        Parameter name used in the message (a file or trace may be part of it).
    value : float
        The value to check.
    allow_zero : bool
        Accept 0 as well.
    unit : str
        Unit put after the bound in the message (``"fs must be finite and > 0 Hz"``).
    error : ValueError subclass
        The exception raised (``aeproc`` passes :class:`aeproc.core.errors.AeprocError`).
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        bound = ("≥ 0" if allow_zero else "> 0") + (f" {unit}" if unit else "")
        raise error(f"{name} must be finite and {bound}, got {value!r}")
    return v


def positive_int(name: str, value: Any, *, minimum: int = 1) -> int:
    """Return ``value`` as an int, or raise if it is not an integer ≥ ``minimum``."""
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f"{name} must be an integer ≥ {minimum}, got {value!r}")
    v = int(value)
    if v < minimum:
        raise ValueError(f"{name} must be an integer ≥ {minimum}, got {value!r}")
    return v


def in_range(name: str, value: Any, lo: float, hi: float, *, closed: str = "both") -> float:
    """Return ``value`` as a float, or raise if it lies outside [lo, hi].

    ``closed`` is one of ``"both"``, ``"left"``, ``"right"``, ``"neither"`` (any other word
    is a programming error: ``ValueError`` naming the four).
    """
    choice("closed", closed, ("both", "left", "right", "neither"))
    v = float(value)
    left_ok = v >= lo if closed in ("both", "left") else v > lo
    right_ok = v <= hi if closed in ("both", "right") else v < hi
    if not (np.isfinite(v) and left_ok and right_ok):
        lb = "[" if closed in ("both", "left") else "("
        rb = "]" if closed in ("both", "right") else ")"
        raise ValueError(f"{name} must lie in {lb}{lo}, {hi}{rb}, got {value!r}")
    return v


def choice(name: str, value: Any, allowed: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise naming the choices."""
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"Unknown {name} {value!r}, must be one of: {', '.join(allowed)}")
    return value


def finite_array(name: str, a: Any, *, ndim: int | None = None, dtype: Any = float) -> np.ndarray:
    """Return ``a`` as an array, or raise if it holds NaN/inf or has the wrong ndim."""
    arr = np.asarray(a, dtype=dtype)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
        raise ValueError(
            f"{name} holds a non-finite value at flat index {bad}: {arr.ravel()[bad].item()!r}"
        )
    return arr


def instance(name: str, value: Any, cls: type) -> Any:
    """Return ``value`` if it is a ``cls``, else raise naming the class expected.

    For settings objects: a plain value where one is expected (``rule="range"`` passed as
    ``classification="range"``) is reported, not silently misread.
    """
    if not isinstance(value, cls):
        raise ValueError(f"{name} must be of type {cls.__name__}, got {value!r}")
    return value


def generator(name: str, rng: Any) -> np.random.Generator:
    """Return ``rng`` as a :class:`numpy.random.Generator`: a Generator as is, an int seed
    through :func:`numpy.random.default_rng` (so ``rng=0`` and
    ``rng=numpy.random.default_rng(0)`` give the same draws), else raise.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise ValueError(f"{name} must be a numpy.random.Generator or an int seed ≥ 0, "
                     f"got {rng!r}")
