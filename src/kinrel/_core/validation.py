"""Input validation shared by every module.

Every user-facing error in kinrel is a :class:`KinrelError` (a ``ValueError``) whose
message names the field, what was expected and what arrived, on one line. The CLI turns
it into ``kinrel: error: ...`` and exit status 2, never a traceback.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = [
    "KinrelError",
    "KinrelWarning",
    "as_float_array",
    "check_choice",
    "check_positive",
    "check_nonnegative",
    "check_probability",
]


class KinrelError(ValueError):
    """A user's input is invalid; the message says which field, what was expected and what came."""


class KinrelWarning(UserWarning):
    """Numerical or modelling trouble that does not stop the computation (say what was reached)."""


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def as_float_array(
    value: Any,
    name: str,
    *,
    ndim_min: int = 0,
    tail: tuple[int | None, ...] = (),
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to a float64 array and check its trailing shape and finiteness.

    Parameters
    ----------
    value : array_like
        The input.
    name : str
        Field name used in error messages.
    ndim_min : int
        Minimum number of dimensions.
    tail : tuple of int or None
        Required trailing dimensions (``None`` = any size).
    finite : bool
        Reject NaN and infinities.

    Returns
    -------
    numpy.ndarray
        A float64 array (a copy only when needed).
    """
    try:
        complex_values = bool(np.iscomplexobj(value))  # numpy would drop the imaginary part with a warning
        arr = None if complex_values else np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise KinrelError(f"{name}: expected numbers, got {_describe(value)}") from None
    if arr is None:
        raise KinrelError(f"{name}: expected real numbers, got complex values")
    if arr.ndim < max(ndim_min, len(tail)):
        raise KinrelError(
            f"{name}: expected an array with at least {max(ndim_min, len(tail))} dimension(s)"
            f"{' ending in ' + str(tail) if tail else ''}, got shape {arr.shape}"
        )
    if tail:
        got = arr.shape[arr.ndim - len(tail):]
        for want, have in zip(tail, got):
            if want is not None and want != have:
                shown = tuple("n" if t is None else t for t in tail)
                raise KinrelError(f"{name}: expected trailing shape {shown}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise KinrelError(
            f"{name}: expected finite numbers, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def check_choice(value: str, name: str, options: Mapping[str, Any] | tuple[str, ...] | list[str]):
    """Return ``options[value]`` (mapping) or ``value`` (sequence); error lists the valid options."""
    keys = list(options.keys()) if isinstance(options, Mapping) else list(options)
    if value not in keys:
        raise KinrelError(f"{name}: expected one of {', '.join(map(str, keys))}; got {value!r}")
    return options[value] if isinstance(options, Mapping) else value


def _scalar(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise KinrelError(f"{name}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise KinrelError(f"{name}: expected a number, got {_describe(value)}") from None
    if not np.isfinite(x):
        raise KinrelError(f"{name}: expected a finite number, got {x}")
    return x


def check_positive(value: Any, name: str) -> float:
    """A finite number > 0."""
    x = _scalar(value, name)
    if x <= 0:
        raise KinrelError(f"{name}: expected a number > 0, got {x:g}")
    return x


def check_nonnegative(value: Any, name: str) -> float:
    """A finite number >= 0."""
    x = _scalar(value, name)
    if x < 0:
        raise KinrelError(f"{name}: expected a number >= 0, got {x:g}")
    return x


def check_probability(value: Any, name: str, *, open_interval: bool = True) -> float:
    """A number in (0, 1) (or [0, 1] with ``open_interval=False``)."""
    x = _scalar(value, name)
    ok = (0 < x < 1) if open_interval else (0 <= x <= 1)
    if not ok:
        rng = "(0, 1)" if open_interval else "[0, 1]"
        raise KinrelError(f"{name}: expected a number in {rng}, got {x:g}")
    return x
