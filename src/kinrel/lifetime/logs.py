"""Failure logs: one system's repairs or many components' lives, read from CSV.

Two different things are recorded in a failure log, and they must not be confused (the
paper's Table 12 does: 27 failures in 5400 h of *one* robot cell next to a Weibull scale
of 9200 h):

* **Component lives** (``kind="lives"``) — the ages at failure (or at suspension) of many
  nominally identical, independent items; any order, suspensions anywhere. Their
  distribution is a life distribution (:mod:`kinrel.lifetime.weibull`).
* **A repairable system's log** (``kind="repairable"``) — the cumulative operating hours
  at successive failures of *one* system that is repaired and keeps running; hours never
  decrease and the only censored row is the last one, the end of observation. Its
  failures form a point process (:mod:`kinrel.lifetime.nhpp`).

:func:`kinrel.lifetime.advice.recommend_model` says which model a log supports and why.
All times are operating hours (the library's SI rule has an exception for life data:
hours stay hours, as every maintenance log writes them).
"""
from __future__ import annotations

import csv
import datetime as _dt
import math
import os
import re
from dataclasses import dataclass
from typing import Literal, Mapping

import numpy as np

from kinrel._core.display import dataframe, field_item, summary
from kinrel._core.validation import KinrelError, as_float_array, check_choice

__all__ = ["FailureLog", "read_failure_log"]

LogKind = Literal["repairable", "lives"]

_FIELDS = ("hours", "type", "accuracy", "date")
_REQUIRED = ("hours", "type")
_TYPE_WORDS = {
    "failure": True, "f": True, "fail": True, "failed": True,
    "censored": False, "c": False, "suspended": False, "suspension": False, "s": False,
    "end": False,
}
_BOOL_WORDS = {
    "true": True, "t": True, "yes": True, "y": True, "1": True,
    "false": False, "f": False, "no": False, "n": False, "0": False, "": False,
}
_MAX_REPORTED = 3
#: The way out named by the errors of a repairable log that reads like a lives log.
_LIVES_WAY_OUT = ("if the rows are ages of independent components (suspensions in any row), read the log "
                  "as kind='lives' (kinrel weibull --kind lives)")


@summary("kind", field_item(lambda g: g.hours.size, "rows"), "n_failures", "n_censored", field_item("end_hours", "end_h"), "source")
@dataclass(frozen=True)
class FailureLog:
    """A failure log: one row per event, in file order.

    Parameters
    ----------
    hours : ndarray, shape (n,)
        Cumulative operating hours at each event (repairable log) or age of the item at
        failure/suspension (lives log).
    failure : ndarray of bool, shape (n,)
        True for a failure, False for a censored row (a suspension; in a repairable log
        the end of observation).
    accuracy : ndarray of bool, shape (n,)
        Whether the failure affected positioning accuracy (False when unknown).
    dates : ndarray of datetime64[D], shape (n,), optional
        Calendar date of each event (NaT where missing); None when the log has none.
    kind : {"repairable", "lives"}
        ``"repairable"``: one system's successive failures, hours non-decreasing, at most
        one censored row and only as the last row (the end of observation).
        ``"lives"``: independent items' ages, any order.
    lines : ndarray of int, shape (n,), optional
        Source line numbers (for messages); defaults to 1..n.
    source : str
        Where the log came from (file name or ``"<array>"``).
    """

    hours: np.ndarray
    failure: np.ndarray
    accuracy: np.ndarray | None = None
    dates: np.ndarray | None = None
    kind: LogKind = "repairable"
    lines: np.ndarray | None = None
    source: str = "<array>"

    def __post_init__(self):
        check_choice(self.kind, "kind", ("repairable", "lives"))
        hours = as_float_array(self.hours, "hours", ndim_min=1).reshape(-1)
        n = hours.size
        failure = np.asarray(self.failure, dtype=bool).reshape(-1)
        accuracy = (np.zeros(n, dtype=bool) if self.accuracy is None
                    else np.asarray(self.accuracy, dtype=bool).reshape(-1))
        lines = (np.arange(1, n + 1) if self.lines is None
                 else np.asarray(self.lines, dtype=np.int64).reshape(-1))
        dates = None if self.dates is None else np.asarray(self.dates, dtype="datetime64[D]").reshape(-1)
        for name, arr in (("failure", failure), ("accuracy", accuracy), ("lines", lines)):
            if arr.size != n:
                raise KinrelError(f"{name}: expected {n} entries (one per event), got {arr.size}")
        if dates is not None and dates.size != n:
            raise KinrelError(f"dates: expected {n} entries (one per event), got {dates.size}")
        where = f"failure log {self.source}"
        if n == 0:
            raise KinrelError(f"{where}: expected at least one event, got none")
        if not failure.any():
            raise KinrelError(f"{where}: type: expected at least one failure, got "
                              f"{n} censored row(s) and no failures (a failure row's type is failure, f, fail or failed)")
        for i in range(n):
            h = hours[i]
            if h < 0 or (failure[i] and h == 0):
                want = "> 0 for a failure" if failure[i] else ">= 0"
                raise KinrelError(f"{where}: line {lines[i]}: hours: expected a number {want}, got {h:g}")
        if self.kind == "repairable":
            dec = np.nonzero(np.diff(hours) < 0)[0]
            if dec.size:
                i = dec[0] + 1
                raise KinrelError(
                    f"{where}: line {lines[i]}: hours: expected non-decreasing cumulative hours in a "
                    f"repairable log, got {hours[i]:g} after {hours[i - 1]:g} (line {lines[i - 1]}); "
                    f"{_LIVES_WAY_OUT}")
            fh = hours[failure]
            tie = np.nonzero(np.diff(fh) == 0)[0]
            if tie.size:
                fl = lines[failure]
                raise KinrelError(
                    f"{where}: line {fl[tie[0] + 1]}: hours: two failures at the same time {fh[tie[0]]:g} h "
                    f"(also line {fl[tie[0]]}); a repairable log's failures happen one after another: give "
                    "the hours more precisely, or one row if they are one event")
            cens = np.nonzero(~failure)[0]
            if cens.size and (cens.size > 1 or cens[0] != n - 1):
                i = cens[0]
                raise KinrelError(
                    f"{where}: line {lines[i]}: type: a censored row marks the end of observation of a "
                    f"repairable log and must be its only censored row and its last row; {_LIVES_WAY_OUT}")
            if dates is not None:
                ok = ~np.isnat(dates)
                d = dates[ok]
                bad = np.nonzero(d[1:] < d[:-1])[0]
                if bad.size:
                    idx = np.nonzero(ok)[0]
                    i, j = idx[bad[0] + 1], idx[bad[0]]
                    raise KinrelError(
                        f"{where}: line {lines[i]}: date: expected dates in order in a repairable log, "
                        f"got {d[bad[0] + 1]} after {d[bad[0]]} (line {lines[j]}); correct the date, or drop the date column; "
                        f"{_LIVES_WAY_OUT}")
        object.__setattr__(self, "hours", hours)
        object.__setattr__(self, "failure", failure)
        object.__setattr__(self, "accuracy", accuracy & failure)
        object.__setattr__(self, "dates", dates)
        object.__setattr__(self, "lines", lines)

    # -- summaries -------------------------------------------------------------------
    def to_dataframe(self):
        """One row per event, in file order (needs pandas): ``time_h``, ``failure``, ``accuracy``
        (where the log has it), ``date`` (where it has dates), ``line``."""
        cols = {"time_h": self.hours, "failure": self.failure}
        if self.accuracy is not None:
            cols["accuracy"] = self.accuracy
        if self.dates is not None:
            cols["date"] = self.dates
        if self.lines is not None:
            cols["line"] = self.lines
        return dataframe(cols, "FailureLog")

    @property
    def n_failures(self) -> int:
        return int(self.failure.sum())

    @property
    def n_censored(self) -> int:
        return int((~self.failure).sum())

    @property
    def n_accuracy_failures(self) -> int:
        return int(self.accuracy.sum())

    @property
    def failure_hours(self) -> np.ndarray:
        """Hours of the failures, shape (n_failures,), in file order."""
        return self.hours[self.failure]

    @property
    def end_hours(self) -> float:
        """End of observation: the largest hours value in the log."""
        return float(self.hours.max())

    @property
    def truncation(self) -> Literal["time", "failure"]:
        """``"time"`` when observation continued past the last failure, else ``"failure"``."""
        return "time" if self.end_hours > self.failure_hours.max() else "failure"

    # -- derived logs ----------------------------------------------------------------
    def accuracy_only(self) -> "FailureLog":
        """The log restricted to failures that affected accuracy.

        Other failures become the end of observation if they were last (repairable log)
        or are dropped; in a lives log they become suspensions at their age (a competing
        risk: the item left the population without an accuracy failure).
        """
        if not self.accuracy.any():
            raise KinrelError(f"failure log {self.source}: accuracy: expected at least one failure "
                              "flagged as affecting accuracy, got none (set the 'accuracy' column to true on those rows, "
                              "or drop --accuracy-only)")
        if self.kind == "lives":
            return FailureLog(self.hours, self.accuracy, self.accuracy, self.dates, "lives",
                              self.lines, self.source)
        keep = np.nonzero(self.accuracy)[0]
        last = len(self.hours) - 1
        if self.hours[last] > self.hours[keep[-1]]:
            keep = np.append(keep, last)
        fail = self.accuracy[keep]
        return FailureLog(self.hours[keep], fail, self.accuracy[keep],
                          None if self.dates is None else self.dates[keep], "repairable",
                          self.lines[keep], self.source)

    def with_end(self, end_hours: float) -> "FailureLog":
        """A repairable log observed until ``end_hours`` (>= the last failure): its failures
        plus, when later than the last failure, a censored end row."""
        if self.kind != "repairable":
            raise KinrelError("end_time: only a repairable log has an end of observation, got a lives log "
                              "(leave out the end time, or read one system's log as kind='repairable')")
        end = float(end_hours)
        last = float(self.failure_hours.max())
        if not end >= last:
            raise KinrelError(f"end_time: expected >= the last failure ({last:g} h), got {end:g}")
        keep = np.nonzero(self.failure)[0]
        hours, fail, acc, lines = self.hours[keep], self.failure[keep], self.accuracy[keep], self.lines[keep]
        dates = None if self.dates is None else self.dates[keep]
        if end > last:
            hours, fail, acc = np.append(hours, end), np.append(fail, False), np.append(acc, False)
            lines = np.append(lines, lines[-1])
            dates = None if dates is None else np.append(dates, np.datetime64("NaT", "D"))
        return FailureLog(hours, fail, acc, dates, "repairable", lines, self.source)

    def life_data(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and censoring flags for a life-distribution fit.

        Returns
        -------
        times : ndarray, shape (m,)
            A lives log: the ages. A repairable log: the times between successive failures
            (from 0 to the first), plus the running time from the last failure to the end
            of observation when positive.
        censored : ndarray of bool, shape (m,)
            True for a suspension (the trailing interval of a repairable log).
        """
        if self.kind == "lives":
            return self.hours.copy(), ~self.failure
        t = self.failure_hours
        gaps = np.diff(np.concatenate([[0.0], t]))
        cens = np.zeros(gaps.size, dtype=bool)
        tail = self.end_hours - t[-1]
        if tail > 0:
            gaps = np.append(gaps, tail)
            cens = np.append(cens, True)
        pos = gaps > 0
        return gaps[pos], cens[pos]


def read_csv_rows(name: str, where: str, items: str) -> tuple[int, list[str], list[tuple[int, str]]]:
    """The header and data rows of a CSV file; blank lines and ``#`` lines are comments.

    Shared by the readers of failure logs and of accuracy checks.

    Parameters
    ----------
    name : str
        The file.
    where : str
        What the file is, to start every message (e.g. ``"failure log x.csv"``).
    items : str
        What its rows hold, for the message on an empty file (e.g. ``"events"``).

    Returns
    -------
    header_line : int
        Line number (1-based) of the header row.
    header : list of str
        Column names, stripped and lower-case.
    rows : list of (int, str)
        Line number and text of each data row.

    Raises
    ------
    KinrelError
        Missing file, a directory, an unreadable file, or no header row.
    """
    try:
        with open(name, newline="", encoding="utf-8-sig") as fh:
            raw = fh.read().splitlines()
    except FileNotFoundError:
        raise KinrelError(f"{where}: file not found") from None
    except IsADirectoryError:
        raise KinrelError(f"{where}: expected a file, got a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise KinrelError(f"{where}: cannot read ({exc.__class__.__name__}: {exc})") from None
    rows = [(i + 1, line) for i, line in enumerate(raw)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise KinrelError(f"{where}: expected a header row and {items}, got an empty file")
    header_line, header_text = rows[0]
    header = [h.strip().lower() for h in csv_cells(header_text, header_line, where)]
    return header_line, header, rows[1:]


def describe_header(header: list[str]) -> str:
    """The header's columns for a message, without echoing a file that is no CSV table (e.g. /etc/passwd)."""
    if len(header) >= 2 and len(header) <= 40 and all(re.fullmatch(r"[\w .()/%\-]{0,40}", h) for h in header):
        return f"got columns {', '.join(header)}"
    return f"got a header of {len(header)} field(s) that is no CSV table header (is this the right file?)"


def csv_cells(text: str, lineno: int, where: str) -> list[str]:
    """The fields of one CSV line; a line the csv module cannot read (a field past its size limit, a NUL) is an error."""
    if len(text) > 100_000:
        raise KinrelError(f"{where}: line {lineno}: expected a CSV row, got a line of {len(text):,} characters")
    try:
        return next(csv.reader([text]))
    except csv.Error as exc:
        raise KinrelError(f"{where}: line {lineno}: not a CSV row ({exc})") from None


def _parse_bool(text: str) -> bool | None:
    return _BOOL_WORDS.get(text.strip().lower())


def read_failure_log(
    path: str | os.PathLike,
    *,
    columns: Mapping[str, str] | None = None,
    kind: LogKind = "repairable",
) -> FailureLog:
    """Read a failure/maintenance log from a CSV file with a header row.

    Lines that are blank or start with ``#`` are comments. Recognised columns (names
    case-insensitive; extra columns ignored):

    ``hours`` (required)
        Cumulative operating hours at the event (repairable) or age (lives).
    ``type`` (required)
        ``failure`` (also ``f``, ``fail``) or ``censored`` (also ``c``, ``suspended``,
        ``suspension``, ``s``, ``end``).
    ``accuracy`` (optional)
        Whether a failure affected positioning accuracy: true/false, yes/no, 1/0, empty = no.
    ``date`` (optional)
        ISO date ``YYYY-MM-DD`` (or ISO date-time; the date part is kept); empty allowed.

    Parameters
    ----------
    path : path-like
        The CSV file.
    columns : mapping, optional
        Map from the field names above to the column names of the user's file, e.g.
        ``{"hours": "op_hours", "type": "event"}``.
    kind : {"repairable", "lives"}
        What the log describes (see :class:`FailureLog`).

    Returns
    -------
    FailureLog

    Raises
    ------
    KinrelError
        Missing file or column, malformed rows (their line numbers are listed), or a log
        that cannot be analysed (no failures, negative hours, decreasing hours or dates in
        a repairable log).
    """
    check_choice(kind, "kind", ("repairable", "lives"))
    mapping = dict(columns or {})
    for key in mapping:
        check_choice(key, "columns", _FIELDS)
    name = os.fspath(path)
    where = f"failure log {name}"
    header_line, header, rows = read_csv_rows(name, where, "events")
    index: dict[str, int] = {}
    for fld in _FIELDS:
        col = mapping.get(fld, fld).strip().lower()
        if col in header:
            index[fld] = header.index(col)
        elif fld in _REQUIRED or fld in mapping:
            raise KinrelError(
                f"{where}: line {header_line}: expected a column {col!r} for {fld!r} in the header, "
                f"{describe_header(header)} (map names with columns={{'{fld}': NAME}} or "
                f"--column {fld}=NAME)")
    hours, failure, accuracy, dates, lines, problems = [], [], [], [], [], []
    for lineno, text in rows:
        cells = csv_cells(text, lineno, where)
        need = max(index.values()) + 1
        if len(cells) < need:
            problems.append(f"line {lineno}: expected at least {need} fields, got {len(cells)}")
            continue
        row_problems = []
        h_text = cells[index["hours"]].strip()
        try:
            h = float(h_text)
            if not math.isfinite(h):
                raise ValueError
        except ValueError:
            row_problems.append(f"line {lineno}: hours: expected a number, got {h_text!r}")
            h = math.nan
        t_text = cells[index["type"]].strip()
        f = _TYPE_WORDS.get(t_text.lower())
        if f is None:
            row_problems.append(f"line {lineno}: type: expected failure or censored, got {t_text!r}")
        a = False
        if "accuracy" in index:
            a_text = cells[index["accuracy"]]
            a = _parse_bool(a_text)
            if a is None:
                row_problems.append(f"line {lineno}: accuracy: expected yes/no, true/false or 1/0, "
                                    f"got {a_text.strip()!r}")
        d = np.datetime64("NaT", "D")
        if "date" in index:
            d_text = cells[index["date"]].strip()
            if d_text:
                try:
                    d = np.datetime64(_dt.date.fromisoformat(d_text[:10]), "D")
                    if len(d_text) > 10:
                        _dt.datetime.fromisoformat(d_text)
                except ValueError:
                    row_problems.append(f"line {lineno}: date: expected an ISO date YYYY-MM-DD, got {d_text!r}")
        if row_problems:
            problems.extend(row_problems)
            continue
        hours.append(h)
        failure.append(f)
        accuracy.append(bool(a))
        dates.append(d)
        lines.append(lineno)
    if problems:
        more = len(problems) - _MAX_REPORTED
        tail = f"; and {more} more" if more > 0 else ""
        raise KinrelError(f"{where}: malformed rows: {'; '.join(problems[:_MAX_REPORTED])}{tail}")
    if not hours:
        raise KinrelError(f"{where}: expected at least one event after the header, got none")
    return FailureLog(
        hours=np.array(hours),
        failure=np.array(failure, dtype=bool),
        accuracy=np.array(accuracy, dtype=bool),
        dates=np.array(dates, dtype="datetime64[D]") if "date" in index else None,
        kind=kind,
        lines=np.array(lines),
        source=name,
    )

