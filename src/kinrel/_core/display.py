"""Short summaries of result objects: a one-line ``repr``, a small HTML table, and pandas tables.

Results are frozen dataclasses holding arrays; the ``repr`` dataclasses generate prints every
array in full (kilobytes for a map). A result class declares instead which of its fields form
its summary, once, with the :func:`summary` class decorator (placed above ``@dataclass``)::

    @summary(estimate("R", "reliability", ci="ci", level="confidence"), "method",
             quantity(None, "elapsed_s", "ms"))
    @dataclass(frozen=True)
    class Result: ...

and gets ``__repr__`` (one line: ``Result(R=0.99712 [0.99690, 0.99734] 95%, method='cv',
12.1 ms)``) and ``_repr_html_`` (a two-column HTML table, every text escaped, for
notebooks) from the one renderer here. Arrays are never printed whole: an array of more than
:data:`INLINE` numbers shows as its shape (``array(64x64)``).

Items of a summary:

* a field name (``"method"``), shown as ``method=<value>``; a dotted path
  (``"operation.reliability"``) or a callable of the object work too;
* :func:`field_item` — the same with its own label, a unit conversion or a format;
* :func:`quantity` — an SI value (m, rad, s) shown in a display unit (``mm``, ``deg``, ``ms``);
* :func:`estimate` — a value with its interval (a ``(low, high)`` pair or a half-width) and level.

Items whose value is None are left out. :func:`dataframe` builds a ``pandas.DataFrame`` for
the ``to_dataframe`` methods, importing pandas only then (it is an optional dependency: the
``notebook`` extra), with a :class:`KinrelError` naming ``pip install pandas`` where it is
missing. :class:`ProgressBar` is the progress bar for the ``progress`` callables (a widget in
notebooks, text on a terminal: ``tqdm.auto``).
"""
from __future__ import annotations

import dataclasses
import html
import math
from typing import Any, Callable, Mapping, Sequence

from kinrel._core.units import ANGLE_UNITS, LENGTH_UNITS
from kinrel._core.validation import KinrelError

__all__ = ["summary", "field_item", "quantity", "estimate", "format_value", "html_table", "dataframe", "user_factor",
           "user_unit", "vector_columns", "parameter_frame", "ProgressBar", "INLINE"]

#: Arrays and sequences of at most this many scalars are shown inline; longer ones by shape/length.
INLINE = 7
#: Strings longer than this are cut (with an ellipsis) in a repr; in HTML, beyond MAX_HTML_TEXT.
MAX_TEXT = 48
MAX_HTML_TEXT = 240

#: Time units a summary may show: name -> seconds per unit.
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0, "h": 3600.0}


def user_factor(unit: str) -> float:
    """Factor from SI (m, rad, s) to ``unit`` (``"mm"``, ``"deg"``, ``"ms"``, ... ; ``""`` = 1)."""
    if not unit:
        return 1.0
    for table in (LENGTH_UNITS, ANGLE_UNITS, TIME_UNITS):
        if unit in table:
            return 1.0 / table[unit]
    raise KinrelError(f"unit: expected one of {sorted({**LENGTH_UNITS, **ANGLE_UNITS, **TIME_UNITS})}, got {unit!r}")


# ===================================================================== value formatting
def _is_number(v: Any) -> bool:
    if isinstance(v, bool):
        return False
    return isinstance(v, (int, float)) or (type(v).__module__ == "numpy" and getattr(v, "ndim", 1) == 0)


def format_number(v: Any, fmt: str = "g") -> str:
    """One scalar: ints with thousands separators; floats with 5 significant digits (``fmt="g"``)
    or as a probability (``fmt="prob"``: digits enough to tell R from 1 and from 0)."""
    if isinstance(v, bool) or type(v).__name__ == "bool_":
        return str(bool(v))
    f = float(v)
    if not math.isfinite(f):
        return str(f)
    if fmt == "prob":
        if 0.0 < f < 1.0:
            if f < 1e-3:
                return f"{f:.3e}"
            digits = max(5, min(12, math.ceil(-math.log10(1.0 - f)) + 2)) if f > 0.999 else 5
            return f"{f:.{digits}f}"
        return f"{f:g}"
    if fmt == "g":
        if float(f).is_integer() and abs(f) < 1e15 and (isinstance(v, int) or "int" in type(v).__name__):
            return f"{int(f):,}"
        return f"{f:.5g}"
    return format(f, fmt)


def format_value(v: Any, fmt: str = "g", *, quote: bool = True) -> str:
    """A short text for any field value: never a whole array (see :data:`INLINE`); strings quoted with ``quote``."""
    if v is None or isinstance(v, bool):
        return str(v)
    if _is_number(v):
        return format_number(v, fmt)
    if isinstance(v, str):
        n = MAX_TEXT if quote else MAX_HTML_TEXT
        if len(v) > n:  # a path keeps its end (the file name), other text its beginning
            v = "…" + v[-(n - 1):] if "/" in v or "\\" in v else v[:n - 1] + "…"
        return repr(v) if quote else v
    shape = getattr(v, "shape", None)
    if shape is not None and hasattr(v, "dtype"):  # an array
        if v.ndim <= 1 and v.size <= INLINE and v.dtype.kind in "biuf":
            return "[" + ", ".join(format_number(x, fmt) for x in v.tolist()) + "]"
        return "array(" + "x".join(str(int(s)) for s in shape) + ")" if shape else format_value(v.item(), fmt)
    if isinstance(v, Mapping):
        return f"{{{len(v)} keys}}"
    if isinstance(v, (tuple, list)):
        if len(v) <= INLINE and all(v_ is None or _is_number(v_) or isinstance(v_, str) and len(v_) <= 16 for v_ in v):
            return "(" + ", ".join(format_value(x, fmt, quote=quote) for x in v) + ("," if len(v) == 1 else "") + ")"
        return f"({len(v)} items)"
    if getattr(type(v), "__kinrel_summary__", None) is not None:
        return f"<{type(v).__name__}>"
    text = repr(v)
    return text if len(text) <= MAX_TEXT else f"<{type(v).__name__}>"


# ===================================================================== summary items
def _getter(attr: str | Callable[[Any], Any]) -> Callable[[Any], Any]:
    if callable(attr):
        return attr
    parts = attr.split(".")

    def get(obj):
        for p in parts:
            if obj is None:
                return None
            obj = getattr(obj, p)
        return obj
    return get


@dataclasses.dataclass(frozen=True)
class Item:
    """One entry of a summary: a label (None: the value alone) and how to get and show it."""

    label: str | None
    get: Callable[[Any], Any]
    text: Callable[[Any, Any, bool], str]  # (value, obj, quote strings) -> text
    name: str = "value"  # the row label in HTML where ``label`` is None

    def render(self, obj, *, html: bool = False) -> tuple[str | None, str] | None:
        v = self.get(obj)
        if v is None:
            return None
        return (self.label or self.name) if html else self.label, self.text(v, obj, not html)


def field_item(attr: str | Callable, label: str | None = "", *, unit: str = "", fmt: str = "g") -> Item:
    """A field (or dotted path, or callable of the object) shown as ``label=value[ unit]``.

    ``label=""`` uses the attribute name; ``label=None`` shows the value alone. With ``unit``
    the value (SI) is converted to that display unit (:func:`user_factor`)."""
    if label == "":
        label = attr if isinstance(attr, str) else None
    factor = user_factor(unit)

    def text(v, obj, quote):
        if unit:
            import numpy as np
            if isinstance(v, (tuple, list)):
                v = [np.nan if x is None else x for x in v]
            v = np.asarray(v, dtype=float) * factor
            return format_value(v if v.ndim else float(v), fmt) + " " + unit
        return format_value(v, fmt, quote=quote)
    return Item(label, _getter(attr), text, _name(attr))


def quantity(label: str | None, attr: str | Callable, unit: str, *, fmt: str = "g") -> Item:
    """An SI value shown in ``unit``: ``quantity("RP", "rp", "mm")`` -> ``RP=0.0031 mm``."""
    return field_item(attr, label, unit=unit, fmt=fmt)


def estimate(label: str | None, attr: str | Callable, *, ci: str | Callable | None = None,
             half_width: str | Callable | None = None, level: str | Callable | float | None = None,
             unit: str = "", fmt: str = "prob") -> Item:
    """A value with its interval: ``R=0.99712 [0.99690, 0.99734] 95%`` (``ci``: a (low, high) pair)
    or ``R=0.9971 ± 0.0002`` (``half_width``); ``level`` a field or a number in (0, 1)."""
    get_ci = None if ci is None else _getter(ci)
    get_hw = None if half_width is None else _getter(half_width)
    get_level = (lambda obj: level) if isinstance(level, float) else (None if level is None else _getter(level))
    factor = user_factor(unit)
    suffix = f" {unit}" if unit else ""

    def text(v, obj, quote):
        out = format_number(float(v) * factor, fmt)
        pair = None if get_ci is None else get_ci(obj)
        hw = None if get_hw is None else get_hw(obj)
        if pair is not None and len(pair) == 2 and all(p is not None for p in pair):
            out += f" [{format_number(float(pair[0]) * factor, fmt)}, {format_number(float(pair[1]) * factor, fmt)}]"
        elif hw is not None and math.isfinite(float(hw)):
            out += f" ± {format_number(float(hw) * factor, '.2g')}"
        else:
            return out + suffix
        out += suffix
        lv = None if get_level is None else get_level(obj)
        if lv is not None:
            out += f" {float(lv):.0%}"
        return out
    return Item(label, _getter(attr), text, _name(attr))


def _name(attr) -> str:
    return attr.rsplit(".", 1)[-1].removesuffix("_s") if isinstance(attr, str) else "value"


def _as_item(spec) -> Item:
    return spec if isinstance(spec, Item) else field_item(spec)


# ===================================================================== the renderers
def summary_items(obj, *, html: bool = False) -> list[tuple[str | None, str]]:
    """The (label, text) pairs of an object's summary (items whose value is None left out;
    ``html``: every item labelled, strings unquoted)."""
    out = []
    for item in type(obj).__kinrel_summary__:
        r = item.render(obj, html=html)
        if r is not None:
            out.append(r)
    return out


def summary_repr(obj) -> str:
    """``ClassName(label=value, value, ...)`` on one line."""
    parts = [t if lab is None else f"{lab}={t}" for lab, t in summary_items(obj)]
    return f"{type(obj).__name__}(" + ", ".join(parts) + ")"


def html_table(title: str, rows: Sequence[tuple[str, str]], *, header: Sequence[str] | None = None,
               body: Sequence[Sequence[str]] | None = None) -> str:
    """A small HTML table: a caption, label/value rows, and optionally a row table; every text escaped."""
    e = html.escape
    out = ['<table class="kinrel-summary">', f"<caption>{e(title)}</caption>"]
    if rows:
        out.append("<tbody>")
        out += [f"<tr><th>{e(lab)}</th><td>{e(t)}</td></tr>" for lab, t in rows]
        out.append("</tbody>")
    out.append("</table>")
    if header is not None and body is not None:
        out.append('<table class="kinrel-rows"><thead><tr>' + "".join(f"<th>{e(h)}</th>" for h in header)
                   + "</tr></thead><tbody>")
        out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in body]
        out.append("</tbody></table>")
    return "\n".join(out)


def summary_html(obj) -> str:
    """The summary as an HTML table (label / value; unlabelled items under ``value``)."""
    return html_table(type(obj).__name__, summary_items(obj, html=True))


def summary(*items) -> Callable[[type], type]:
    """Class decorator (above ``@dataclass``): the one-line ``__repr__`` and ``_repr_html_`` of these items.

    With no items every dataclass field is shown (arrays by shape)."""
    def deco(cls: type) -> type:
        specs = items or tuple(f.name for f in dataclasses.fields(cls))
        cls.__kinrel_summary__ = tuple(_as_item(s) for s in specs)
        cls.__repr__ = summary_repr
        if "_repr_html_" not in cls.__dict__:
            cls._repr_html_ = summary_html
        return cls
    return deco


# ===================================================================== tables
def dataframe(columns: Mapping[str, Any], where: str):
    """A ``pandas.DataFrame`` of these columns (pandas is imported here; an optional dependency)."""
    try:
        import pandas as pd
    except ImportError:
        raise KinrelError(f"{where}.to_dataframe: needs pandas, which is not installed; "
                          "pip install pandas (or pip install 'kinrel[notebook]')") from None
    return pd.DataFrame(dict(columns))


#: The display unit of each SI unit in tables: metres as millimetres, radians as degrees.
USER_UNITS: dict[str, str] = {"m": "mm", "rad": "deg"}


def user_unit(si_unit: str) -> tuple[str, float]:
    """``"m"`` -> ``("mm", 1000)``, ``"rad"`` -> ``("deg", 57.29...)``; any other unit unchanged with factor 1."""
    u = USER_UNITS.get(si_unit, si_unit)
    return u, (user_factor(u) if u in USER_UNITS.values() else 1.0)


def vector_columns(values, names: Sequence[str], unit: str) -> dict[str, Any]:
    """Columns ``{name}_{unit}`` of the last axis of an SI array (..., k), flattened, in ``unit``.

    ``vector_columns(q, ["q1", "q2"], "deg")`` -> ``{"q1_deg": ..., "q2_deg": ...}``."""
    import numpy as np
    a = np.asarray(values, dtype=float)
    a = a.reshape(-1, a.shape[-1]) * user_factor(unit)
    return {f"{n}_{unit}": a[:, k] for k, n in enumerate(names)}


def parameter_frame(where: str, names: Sequence[str], estimate: Any, *, units: Sequence[str] | None = None,
                    std_error: Any = None, ci_low: Any = None, ci_high: Any = None,
                    extra: Mapping[str, Any] | None = None):
    """The table of a fit: one row per parameter, as a ``pandas.DataFrame`` (needs pandas).

    Columns ``parameter``, ``unit``, ``estimate``, ``std_error``, ``ci_low``, ``ci_high`` (NaN
    where not given) and then ``extra``. Rows whose SI unit is ``m`` or ``rad`` are shown in mm
    or degrees (:func:`user_unit`; the ``unit`` column names the unit of each row)."""
    import numpy as np
    m = len(names)
    si = tuple(units) if units is not None else ("",) * m
    shown = [user_unit(u) for u in si]
    f = np.array([fac for _, fac in shown])

    def col(v):
        if v is None:
            return np.full(m, np.nan)
        return np.array([np.nan if x is None else x for x in np.asarray(v, dtype=object).ravel()], dtype=float) * f
    cols = {"parameter": list(names), "unit": [u for u, _ in shown], "estimate": col(estimate),
            "std_error": col(std_error), "ci_low": col(ci_low), "ci_high": col(ci_high), **(extra or {})}
    return dataframe(cols, where)


# ===================================================================== progress
class ProgressBar:
    """A progress bar fed by the progress dicts of estimators, maps and reports (``tqdm.auto``:
    a widget in a notebook, a text bar on stderr elsewhere).

    Use it as the ``progress`` callable, in a ``with`` block (the bar closes at its end)::

        with ProgressBar() as bar:
            r = estimate(problem, "mc", ci_half_width=1e-4, progress=bar)

    It shows only once a run has lasted ``min_seconds``; ``enabled=False`` silences it.
    """

    def __init__(self, enabled: bool = True, min_seconds: float = 1.0):
        self.enabled = enabled
        self.min_seconds = min_seconds
        self._bar = None
        self._t0 = None

    def __enter__(self):
        import time

        self._t0 = time.perf_counter()
        return self

    def __call__(self, info: dict) -> None:
        if not self.enabled:
            return
        import time

        if self._t0 is None:
            self._t0 = time.perf_counter()
        if self._bar is None:
            if time.perf_counter() - self._t0 < self.min_seconds:
                return
            import sys

            from tqdm.auto import tqdm

            self._bar = tqdm(total=1000, file=sys.stderr, leave=False, bar_format="{l_bar}{bar}| {postfix}")
        frac = float(info.get("fraction", 0.0))
        self._bar.n = int(1000 * min(max(frac, 0.0), 1.0))
        post = []
        if "samples" in info:
            post.append(f"N={info['samples']:,}")
        if info.get("reliability") is not None:
            post.append(f"R={info['reliability']:.6f}")
        if info.get("half_width") is not None:
            post.append(f"±{info['half_width']:.1e}")
        if "label" in info:
            self._bar.set_description(str(info["label"]))
        self._bar.set_postfix_str(" ".join(post))
        self._bar.refresh()

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        return False
