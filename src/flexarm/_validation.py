"""Small validators shared by every layer; each message names the object, the parameter,
the constraint, the unit and the offending value."""

from __future__ import annotations

import difflib
import math
import numbers
import warnings
from collections.abc import Iterable, Sequence

import numpy as np

from .errors import DimensionError, ParameterError


def renamed(owner: str, new: str, value, old: str, old_value, default=None, stacklevel: int = 3):
    """The value of parameter ``new`` where ``old`` is its deprecated name: ``old_value``
    (with a DeprecationWarning) when only the old name was given, ``default`` when
    neither; giving both is a ParameterError."""
    if old_value is None:
        return default if value is None else value
    if value is not None:
        raise ParameterError(
            f"{owner}: give {new} only ({old} is its deprecated name), got both "
            f"{new}={value!r} and {old}={old_value!r}"
        )
    warnings.warn(
        f"{owner}: {old} is deprecated, use {new} (the same quantity)",
        DeprecationWarning,
        stacklevel=stacklevel,
    )
    return old_value


def deprecated_alias(owner: str, old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that attribute ``old`` is now ``new``."""
    warnings.warn(
        f"{owner}.{old} is deprecated, use {owner}.{new} (the same quantity)",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def _where(owner: str, name: str) -> str:
    return f"{owner}.{name}" if owner else name


def real(owner: str, name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float; reject bools, strings and other non-reals with TypeError."""
    if isinstance(value, bool) or isinstance(value, np.bool_):
        raise TypeError(
            f"{_where(owner, name)}: expected a real number ({unit}), got bool {value!r}"
        )
    if isinstance(value, str):
        raise TypeError(
            f"{_where(owner, name)}: expected a real number ({unit}), got str {value!r}"
        )
    if value is None:
        raise TypeError(f"{_where(owner, name)}: expected a real number ({unit}), got None")
    if not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "fiu":
            return float(value)
        raise TypeError(
            f"{_where(owner, name)}: expected a real number ({unit}), got "
            f"{type(value).__name__} {value!r}"[:200]
        )
    return float(value)


def positive(owner: str, name: str, value, unit: str) -> float:
    v = real(owner, name, value, unit)
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(
            f"{_where(owner, name)} must be positive and finite ({unit}), got {v!r}"
        )
    return v


def nonnegative(owner: str, name: str, value, unit: str, why: str = "") -> float:
    v = real(owner, name, value, unit)
    if not (math.isfinite(v) and v >= 0.0):
        extra = f" ({why})" if why else ""
        raise ParameterError(
            f"{_where(owner, name)} must be >= 0 and finite ({unit}){extra}, got {v!r}"
        )
    return v


def finite(owner: str, name: str, value, unit: str) -> float:
    v = real(owner, name, value, unit)
    if not math.isfinite(v):
        raise ParameterError(f"{_where(owner, name)} must be finite ({unit}), got {v!r}")
    return v


def integer(owner: str, name: str, value, low: int, high: int | None = None) -> int:
    rng = f"in [{low}, {high}]" if high is not None else f">= {low}"
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TypeError(
            f"{_where(owner, name)} must be an integer {rng}, got {type(value).__name__} {value!r}"
        )
    v = int(value)
    if v < low or (high is not None and v > high):
        raise ParameterError(f"{_where(owner, name)} must be an integer {rng}, got {v}")
    return v


def choice(owner: str, name: str, value, valid: Sequence[str]) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{_where(owner, name)} must be a string, one of {', '.join(valid)}")
    if value not in valid:
        raise ParameterError(f"unknown {_where(owner, name)} {value!r}; valid: {', '.join(valid)}")
    return value


def _reject_bools(owner: str, name: str, value, unit: str) -> None:
    """Booleans are not numbers (Python's True is an int): reject them inside arrays too."""
    if isinstance(value, bool | np.bool_) or (
        isinstance(value, np.ndarray) and value.dtype.kind == "b"
    ):
        raise TypeError(f"{_where(owner, name)}: expected numbers ({unit}), got booleans")
    if isinstance(value, list | tuple):
        for item in value:
            _reject_bools(owner, name, item, unit)


def float_array(owner: str, name: str, value, unit: str = "", what: str = "an array of numbers"):
    """``value`` as a float array (a copy); None, strings, booleans, complex numbers and
    ragged nesting are refused with a TypeError that names the parameter."""
    where = _where(owner, name)
    if value is None:
        raise TypeError(f"{where}: expected {what} ({unit}), got None")
    if isinstance(value, str | bytes):
        raise TypeError(f"{where}: expected {what} ({unit}), got str {value!r}")
    _reject_bools(owner, name, value, unit)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise TypeError(f"{where}: expected {what} ({unit}), got a ragged sequence") from None
    kind = arr.dtype.kind
    if kind == "c":
        raise TypeError(f"{where}: expected real numbers ({unit}), got complex {value!r}")
    if kind in "USV":
        raise TypeError(f"{where}: expected {what} ({unit}), got strings {value!r}")
    if kind in "fiu":
        return arr.astype(float)  # a copy
    for item in arr.ravel():  # object arrays: name the first offender
        if item is None or isinstance(item, str | bytes | complex) or not _is_real(item):
            got = "None" if item is None else f"{type(item).__name__} {item!r}"
            raise TypeError(f"{where}: expected {what} ({unit}), got an entry {got}")
    return arr.astype(float)


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) or (
        isinstance(x, np.ndarray) and x.shape == () and x.dtype.kind in "fiu"
    )


def vector(owner: str, name: str, value, length: int, unit: str = "") -> np.ndarray:
    """Return a finite float vector of the given length (a copy)."""
    arr = float_array(owner, name, value, unit)
    if arr.ndim == 0 and length == 1:
        arr = arr.reshape(1)
    if arr.shape != (length,):
        raise DimensionError(
            f"{_where(owner, name)} must have shape ({length},), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"all components of {_where(owner, name)} must be finite, got {arr}")
    return arr


def matrix(owner: str, name: str, value, shape: tuple[int, int], unit: str = "") -> np.ndarray:
    arr = float_array(owner, name, value, unit, "a matrix of numbers")
    if arr.shape != shape:
        raise DimensionError(
            f"{_where(owner, name)} must have shape {shape}, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"all entries of {_where(owner, name)} must be finite, got {arr}")
    return arr


def gain_matrix(owner: str, name: str, value, n: int, unit: str = "") -> np.ndarray:
    """A gain given as a scalar, a length-n diagonal or an n x n symmetric positive definite matrix."""
    if isinstance(value, str | bool):
        raise TypeError(
            f"{_where(owner, name)}: expected a number, vector or matrix, got {value!r}"
        )
    arr = float_array(owner, name, value, unit, "a number, vector or matrix")
    if arr.ndim == 0:
        arr = arr * np.eye(n)
    elif arr.ndim == 1:
        if arr.shape != (n,):
            raise DimensionError(
                f"{_where(owner, name)} diagonal must have {n} entries, got {arr.shape[0]}"
            )
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise DimensionError(f"{_where(owner, name)} must be {n}x{n}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"all entries of {_where(owner, name)} must be finite, got {arr}")
    if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ParameterError(
            f"{_where(owner, name)} must be symmetric positive definite, got {arr}"
        )
    lam = float(np.linalg.eigvalsh(arr).min())
    if lam <= 0.0:
        raise ParameterError(
            f"{_where(owner, name)} must be symmetric positive definite ({unit}) "
            f"(min eigenvalue {lam:.3g})"
        )
    return arr


def open_interval_vector(owner: str, name: str, value, length: int, low: float, high: float):
    arr = vector(owner, name, value, length)
    bad = (arr <= low) | (arr >= high)
    if np.any(bad):
        raise ParameterError(
            f"{_where(owner, name)} must satisfy {low:g} < {name} < {high:g} for every entry "
            f"(dimensionless), got {arr.tolist()}"
        )
    return arr


def nearest(word: str, valid: Iterable[str]) -> str | None:
    m = difflib.get_close_matches(word, list(valid), n=1, cutoff=0.5)
    return m[0] if m else None


def unknown_key_message(
    key: str, valid: Iterable[str], where: str = "", near: str | None = None
) -> str:
    valid = sorted(valid)
    near = near or nearest(key, valid)
    hint = f"; did you mean {near!r}?" if near else ""
    loc = f" in {where}" if where else ""
    return f"unknown key {key!r}{loc}{hint} (valid: {', '.join(valid)})"
