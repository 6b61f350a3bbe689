"""The fleet database: connect, create or migrate, add robots, import checks and failures.

A database is named by a URL (``sqlite:///fleet.db``, ``postgresql://user@host/db``) or by
a plain file path (SQLite). Every change is one transaction:

* a file import parses and validates the *whole* file first (a malformed row rejects the
  file, naming its line), then writes every row in one transaction; a kill or crash before
  the commit leaves the database as it was (SQLite's journal, PostgreSQL's MVCC);
* the SHA-256 of each imported file is stored (unique per kind): the same file twice adds
  nothing; a row already present with the same values (natural keys: robot and hours for
  checks and calibrations, robot, hours and component for failures) is skipped, one that
  contradicts the stored row rejects the file;
* a robot's checks must have operating hours that increase with time.

SQLite runs in WAL mode with ``BEGIN IMMEDIATE`` for writes (one writer at a time, readers
go on) and foreign keys on; PostgreSQL writes lock the robot's row (``SELECT ... FOR
UPDATE``), so concurrent writers to one robot queue. SQL is built with SQLAlchemy Core
(bound parameters only).

The degradation measure of a check (column ``measure``, mm²) is ``trace_mm2`` when the
file gives it, else ``sigma_x_mm² + sigma_y_mm² + sigma_z_mm²`` (the trace of the position
covariance), both of kind ``"trace"``; a check that gives only ``rp_mm`` (ISO 9283
repeatability) has measure ``rp_mm²`` of kind ``"rp2"`` (under proportional growth of Σq,
RP scales with the square root of the covariance, so RP² is proportional to the trace). One
robot's checks are all of one kind.
"""
from __future__ import annotations

import csv
import datetime as _dt
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from kinrel._core.validation import KinrelError, check_choice
from kinrel.fleet.schema import SCHEMA_HEAD, calibrations, checks, failures, imports, robots, targets
from kinrel.lifetime.logs import read_csv_rows

__all__ = [
    "database_url", "open_db", "init_db", "schema_revision", "add_robot", "import_robots", "import_checks",
    "import_failures", "add_calibration", "import_calibrations", "calibration_record", "import_iso9283", "post_check",
    "post_failure", "ImportResult", "integrity_check", "robot_serials",
    "UnknownRobot", "Conflict",
]

VERSION_TABLE = "kinrel_schema_version"
_BOOL = {"true": True, "t": True, "yes": True, "y": True, "1": True,
         "false": False, "f": False, "no": False, "n": False, "0": False}
_RESETS = ("total", "excess")


class UnknownRobot(KinrelError):
    """A serial number that is not in the fleet (the API answers 404)."""


class Conflict(KinrelError):
    """A row that contradicts a stored one, or a duplicate serial (the API answers 409)."""


# ----------------------------------------------------------------------------- connecting
def database_url(db: str) -> str:
    """The SQLAlchemy URL of ``db`` (a URL, or a file path for SQLite).

    ``postgresql://`` and ``postgres://`` use the psycopg (3) driver.
    """
    if not isinstance(db, (str, os.PathLike)) or not str(db):
        raise KinrelError(f"db: expected a database URL or an SQLite file path, got {db!r}")
    text = os.fspath(db)
    for prefix in ("postgresql://", "postgres://"):
        if text.startswith(prefix):
            return "postgresql+psycopg://" + text[len(prefix):]
    if "://" in text:
        if not (text.startswith("sqlite") or text.startswith("postgresql+")):
            raise KinrelError(f"db: expected sqlite:///FILE, postgresql://... or a file path, got {text.split('://')[0]}://...")
        return text
    return "sqlite:///" + str(Path(text))


def _sqlite_events(engine) -> None:
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, record):
        dbapi_conn.isolation_level = None  # kinrel emits BEGIN itself (below)
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=60000")
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: durable across a process kill
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE" if conn.get_execution_options().get("kinrel_write") else "BEGIN")


def _engine(url: str):
    from sqlalchemy import create_engine
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        if url.startswith("sqlite"):
            path = url.split("///", 1)[-1]
            if path and path != ":memory:" and not Path(path).parent.is_dir():
                raise KinrelError(f"db: the folder of {path!r} does not exist; create it or give another path")
            eng = create_engine(url, connect_args={"timeout": 60, "check_same_thread": False})
            _sqlite_events(eng)
        else:
            eng = create_engine(url, pool_size=8, max_overflow=64, pool_timeout=60)
    except (ArgumentError, NoSuchModuleError) as exc:
        raise KinrelError(f"db: cannot use {url!r} ({exc})") from None
    return eng


def _alembic_config(conn):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", "kinrel.fleet:migrations")
    cfg.set_main_option("version_table", VERSION_TABLE)
    cfg.attributes["connection"] = conn
    return cfg


def _operational(exc, url) -> KinrelError:
    first = str(getattr(exc, "orig", exc)).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return KinrelError(f"db: cannot open {_safe(url)} ({first})")


def _safe(url: str) -> str:
    """The URL without a password."""
    if "@" in url and "://" in url:
        head, tail = url.split("://", 1)
        cred, host = tail.rsplit("@", 1)
        return f"{head}://{cred.split(':', 1)[0]}@{host}"
    return url


def schema_revision(engine) -> str | None:
    """The schema revision stored in the database (None: not a kinrel fleet database)."""
    from alembic.runtime.migration import MigrationContext
    from sqlalchemy.exc import OperationalError

    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn, opts={"version_table": VERSION_TABLE}).get_current_revision()
    except OperationalError as exc:
        raise _operational(exc, str(engine.url)) from None


def init_db(db: str) -> dict:
    """Create the fleet database, or migrate it to the newest schema (Alembic, in one transaction).

    Returns
    -------
    dict
        ``url``, ``revision_before`` (None for a new database), ``revision``.
    """
    from alembic import command
    from sqlalchemy.exc import OperationalError

    url = database_url(db)
    eng = _engine(url)
    before = schema_revision(eng)
    try:
        with eng.connect().execution_options(kinrel_write=True) as conn:
            with conn.begin():
                command.upgrade(_alembic_config(conn), "head")
    except OperationalError as exc:
        raise _operational(exc, url) from None
    after = schema_revision(eng)
    eng.dispose()
    return {"url": _safe(url), "revision_before": before, "revision": after}


def open_db(db: str):
    """An engine on an existing fleet database at the newest schema (else an error saying what to run)."""
    url = database_url(db)
    if url.startswith("sqlite:///") and not Path(url[len("sqlite:///"):]).is_file():
        raise KinrelError(f"db: no database {url[len('sqlite:///'):]!r}; create it with `kinrel fleet init {db}`")
    eng = _engine(url)
    rev = schema_revision(eng)
    if rev != SCHEMA_HEAD:
        eng.dispose()
        what = "is not a kinrel fleet database" if rev is None else f"has schema {rev}, this kinrel needs {SCHEMA_HEAD}"
        raise KinrelError(f"db: {_safe(url)} {what}; run `kinrel fleet init {db}` (creates or migrates)")
    return eng


def _writer(engine):
    return engine.connect().execution_options(kinrel_write=True)


def integrity_check(engine) -> str:
    """SQLite's ``PRAGMA integrity_check`` ("ok" when sound); PostgreSQL: "ok" when the tables answer."""
    from sqlalchemy import func, select

    with engine.connect() as conn:
        if engine.dialect.name == "sqlite":
            return "; ".join(r[0] for r in conn.exec_driver_sql("PRAGMA integrity_check"))
        for t in (robots, checks, failures, calibrations, imports):
            conn.execute(select(func.count()).select_from(t)).scalar_one()
    return "ok"


# ----------------------------------------------------------------------------- values
def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")


def parse_time(value: Any, where: str) -> str:
    """ISO 8601 date or date-time -> ``YYYY-MM-DDTHH:MM:SS`` (UTC when a zone is given)."""
    if isinstance(value, _dt.datetime):
        d = value
    elif isinstance(value, _dt.date):
        d = _dt.datetime(value.year, value.month, value.day)
    else:
        text = str(value).strip()
        try:
            d = _dt.datetime.fromisoformat(text)
        except ValueError:
            raise KinrelError(f"{where}: expected an ISO 8601 date or date-time like 2024-03-01 or "
                              f"2024-03-01T08:30, got {text[:40]!r}") from None
    if d.tzinfo is not None:
        d = d.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    return d.strftime("%Y-%m-%dT%H:%M:%S")


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool):
        raise KinrelError(f"{where}: expected a number, got {value!r}")
    try:
        x = float(str(value).strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise KinrelError(f"{where}: expected a number, got {str(value)[:40]!r}") from None
    if not math.isfinite(x) or x < 0 or (positive and x == 0):
        raise KinrelError(f"{where}: expected a finite number {'> 0' if positive else '>= 0'}, got {x:g}")
    return x


def _optional(record: Mapping, key: str, where: str):
    v = record.get(key)
    if v is None or (isinstance(v, str) and not v.strip()):
        return None
    return _number(v, f"{where}: {key}", positive=True)


def _text(value: Any, where: str, *, limit: int) -> str:
    if value is None:
        return ""
    if not isinstance(value, (str, int, float)) or isinstance(value, bool):
        raise KinrelError(f"{where}: expected text, got {type(value).__name__}")
    text = str(value).strip()
    if len(text) > limit:
        raise KinrelError(f"{where}: expected at most {limit} characters, got {len(text)}")
    return text


def check_record(record: Mapping, where: str) -> dict:
    """One accuracy check (a file row or a posted JSON object) as a row of ``checks`` (without robot)."""
    if not isinstance(record, Mapping):
        raise KinrelError(f"{where}: expected an object with time, hours and a measure, got {type(record).__name__}")
    known = {"serial", "time", "hours", "trace_mm2", "sigma_x_mm", "sigma_y_mm", "sigma_z_mm", "rp_mm", "ap_mm"}
    for key in ("time", "hours"):
        if record.get(key) in (None, ""):
            raise KinrelError(f"{where}: missing {key!r} (a check needs time, hours and trace_mm2, sigma_*_mm or rp_mm)")
    row = {"time": parse_time(record["time"], f"{where}: time"), "hours": _number(record["hours"], f"{where}: hours")}
    vals = {k: _optional(record, k, where) for k in known - {"serial", "time", "hours"}}
    sig = [vals[f"sigma_{a}_mm"] for a in "xyz"]
    if vals["trace_mm2"] is not None:
        row.update(measure=vals["trace_mm2"], measure_kind="trace")
    elif all(s is not None for s in sig):
        row.update(measure=float(sum(s * s for s in sig)), measure_kind="trace")
    elif vals["rp_mm"] is not None:
        row.update(measure=vals["rp_mm"] ** 2, measure_kind="rp2")
    else:
        given = sorted(k for k, v in vals.items() if v is not None)
        raise KinrelError(f"{where}: expected trace_mm2, all of sigma_x_mm/sigma_y_mm/sigma_z_mm, or rp_mm; "
                          f"got {', '.join(given) or 'none'}")
    row.update(sigma_x_mm=sig[0], sigma_y_mm=sig[1], sigma_z_mm=sig[2], rp_mm=vals["rp_mm"], ap_mm=vals["ap_mm"])
    return row


def failure_record(record: Mapping, where: str) -> dict:
    """One failure event as a row of ``failures`` (without robot)."""
    if not isinstance(record, Mapping):
        raise KinrelError(f"{where}: expected an object with date, hours, component, accuracy, got {type(record).__name__}")
    for key in ("date", "hours"):
        if record.get(key) in (None, ""):
            raise KinrelError(f"{where}: missing {key!r} (a failure needs date and hours; component and accuracy optional)")
    acc = record.get("accuracy", False)
    if isinstance(acc, str):
        if acc.strip().lower() not in _BOOL and acc.strip():
            raise KinrelError(f"{where}: accuracy: expected yes/no (true/false, 1/0), got {acc[:20]!r}")
        acc = _BOOL.get(acc.strip().lower(), False)
    elif not isinstance(acc, bool):
        raise KinrelError(f"{where}: accuracy: expected true or false, got {acc!r}")
    return {"date": parse_time(record["date"], f"{where}: date"), "hours": _number(record["hours"], f"{where}: hours"),
            "component": _text(record.get("component"), f"{where}: component", limit=300), "accuracy": bool(acc)}


_CHECK_COLS = ("time", "hours", "measure", "measure_kind", "sigma_x_mm", "sigma_y_mm", "sigma_z_mm", "rp_mm", "ap_mm")


def _same_check(a: Mapping, b: Mapping) -> bool:
    for k in _CHECK_COLS:
        x, y = a[k], b[k]
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0):
                return False
        elif x != y:
            return False
    return True


# ----------------------------------------------------------------------------- robots
def _study_text(path) -> tuple[str, str, Any]:
    from kinrel.study.files import parse_study

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise KinrelError(f"study: cannot read {str(p)!r} ({exc})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise KinrelError(f"study: {p.name} is not valid TOML ({exc})") from None
    study = parse_study(raw, source=str(p.resolve()))
    return text, str(p.resolve()), study


def _robot_values(*, serial, commissioned, model=None, study=None, cell="", studies: dict | None = None) -> dict:
    """A robot's validated row (``robots`` columns but ``created``) and its targets ``[(name, q)]``
    under ``"targets"``; ``studies`` caches parsed study files by path."""
    serial = _text(serial, "serial", limit=120)
    if not serial or "/" in serial or not serial.isprintable():
        raise KinrelError(f"serial: expected a printable serial number without '/', got {serial!r}")
    when = parse_time(commissioned, "commissioned")[:10]
    cell = _text(cell, "cell", limit=200)
    text = path = None
    tgts: list[tuple[str, list[float]]] = []
    if (model is None) == (study is None):
        raise KinrelError("model/study: give exactly one: a catalogue name or URDF (--model) or a study file (--study)")
    if study is not None:
        key = os.fspath(study)
        if studies is None or key not in studies:
            parsed = _study_text(study)
            if studies is not None:
                studies[key] = parsed
        text, path, st = parsed if studies is None else studies[key]
        robot_raw = st.raw.get("robot", {})
        model_name = str(robot_raw.get("name") or robot_raw.get("urdf") or st.model.name)
        kind = "study"
        tgts = [(t.name, [float(v) for v in t.q]) for t in st.targets]
    else:
        model_name = _text(model, "model", limit=500)
        if model_name.lower().endswith(".urdf"):
            if not Path(model_name).is_file():
                raise KinrelError(f"model: URDF file {model_name!r} not found")
            kind, model_name = "urdf", str(Path(model_name).resolve())
        else:
            from kinrel.geometry import get_robot

            get_robot(model_name)  # raises with the list of catalogue names
            kind = "catalogue"
    return {"serial": serial, "model": model_name, "model_kind": kind, "cell": cell, "commissioned": when,
            "study_path": path, "study_toml": text, "targets": tgts}


def _insert_robot(conn, values: Mapping) -> int:
    from sqlalchemy import insert

    row = {k: v for k, v in values.items() if k != "targets"}
    rid = conn.execute(insert(robots).values(**row, created=_now())).inserted_primary_key[0]
    if values["targets"]:
        conn.execute(insert(targets), [{"robot_id": rid, "name": n, "q_rad": json.dumps(q)} for n, q in values["targets"]])
    return int(rid)


def _robot_summary(values: Mapping, rid: int) -> dict:
    return {"serial": values["serial"], "id": rid, "model": values["model"], "model_kind": values["model_kind"],
            "targets": [n for n, _ in values["targets"]]}


def add_robot(engine, *, serial: str, commissioned, model: str | None = None, study=None, cell: str = "") -> dict:
    """Register a robot.

    Parameters
    ----------
    serial : str
        Unique serial number.
    commissioned : str or date
        Commissioning date (ISO 8601).
    model : str, optional
        A catalogue robot name or a URDF file (no R(t) without a study).
    study : path, optional
        A study file (TOML): its robot, error model, targets, tolerance and ``[degradation]``
        (shape, scale, γ, R_min) give the robot's R(t); its targets are stored.
    cell : str

    Returns
    -------
    dict
        ``serial``, ``id``, ``model``, ``model_kind``, ``targets``.
    """
    from sqlalchemy import select

    values = _robot_values(serial=serial, commissioned=commissioned, model=model, study=study, cell=cell)
    with _writer(engine) as conn, conn.begin():
        if conn.execute(select(robots.c.id).where(robots.c.serial == values["serial"])).first() is not None:
            raise Conflict(f"serial: a robot {values['serial']!r} is already in the fleet; serial numbers are unique")
        rid = _insert_robot(conn, values)
    return _robot_summary(values, rid)


#: The stored columns that must agree for a robot row of a file to count as already present.
_ROBOT_SAME = ("model", "model_kind", "cell", "commissioned", "study_toml")


def import_robots(engine, path, *, model: str | None = None, study=None) -> ImportResult:
    """Register the robots of a CSV file in one transaction.

    Columns (header row, ``#`` comments): ``serial``, ``commissioned`` (ISO 8601 date),
    optional ``cell``, and optional ``study`` (a study file) or ``model`` (catalogue name or
    URDF) per row; a row without either takes the ``study``/``model`` argument. Relative
    paths in the file are relative to the file's folder. A serial already in the fleet with
    the same model, cell, commissioning date and study text is skipped; with different ones
    the file is rejected, naming the line; the same file twice adds nothing.
    """
    from sqlalchemy import select

    where, digest, recs = _read_rows(path, "robots", None)
    base = Path(os.fspath(path)).parent
    studies: dict = {}
    parsed, lines = [], {}
    for ln, r in recs:
        at = f"{where}: line {ln}"
        if not r.get("commissioned"):
            raise KinrelError(f"{at}: expected a 'commissioned' date (column commissioned), got {r.get('commissioned', '')!r}")
        row_study, row_model = r.get("study") or None, r.get("model") or None
        if row_study is None and row_model is None:
            row_study, row_model = study, model
        elif row_study is not None and not Path(row_study).is_absolute():
            row_study = base / row_study
        if row_model is not None and row_model.lower().endswith(".urdf") and not Path(row_model).is_absolute():
            row_model = str(base / row_model)
        try:
            values = _robot_values(serial=r["serial"], commissioned=r["commissioned"], model=row_model, study=row_study,
                                   cell=r.get("cell", ""), studies=studies)
        except KinrelError as exc:
            raise KinrelError(f"{at}: {exc}") from None
        if values["serial"] in lines:
            raise Conflict(f"{at}: serial {values['serial']!r} is already on line {lines[values['serial']]}; "
                           "serial numbers are unique")
        lines[values["serial"]] = ln
        parsed.append((ln, values))
    with _writer(engine) as conn, conn.begin():
        if _file_known(conn, "robots", digest):
            return ImportResult("robots", os.fspath(path), digest, len(parsed), 0, 0, True)
        stored = {}
        wanted = sorted(lines)
        for i in range(0, len(wanted), 500):
            q = select(robots.c.serial, *[robots.c[k] for k in _ROBOT_SAME]).where(robots.c.serial.in_(wanted[i:i + 500]))
            stored.update({row.serial: row for row in conn.execute(q)})
        added = skipped = 0
        for ln, values in parsed:
            prev = stored.get(values["serial"])
            if prev is not None:
                diff = [k for k in _ROBOT_SAME if getattr(prev, k) != values[k]]
                if diff:
                    raise Conflict(f"{where}: line {ln}: robot {values['serial']!r} is already in the fleet with a different "
                                   f"{', '.join(diff)}; serial numbers are unique")
                skipped += 1
                continue
            _insert_robot(conn, values)
            added += 1
        _record_file(conn, "robots", path, digest, added)
    return ImportResult("robots", os.fspath(path), digest, len(parsed), added, skipped, False)


def robot_serials(engine) -> list[str]:
    from sqlalchemy import select

    with engine.connect() as conn:
        return [r[0] for r in conn.execute(select(robots.c.serial).order_by(robots.c.serial))]


def _robot_ids(conn, serials: Iterable[str], where: str, lines: Mapping[str, int] | None = None,
               lock: bool = False) -> dict[str, int]:
    from sqlalchemy import select

    wanted = sorted(set(serials))
    found: dict[str, int] = {}
    for i in range(0, len(wanted), 500):
        q = select(robots.c.serial, robots.c.id).where(robots.c.serial.in_(wanted[i:i + 500])).order_by(robots.c.id)
        if lock:
            q = q.with_for_update()
        found.update({s: int(r) for s, r in conn.execute(q)})
    missing = [s for s in wanted if s not in found]
    if missing:
        s = missing[0]
        at = f"line {lines[s]}: " if lines and s in lines else ""
        raise UnknownRobot(f"{where}: {at}unknown robot {s!r}; add it first with `kinrel fleet add-robot`")
    return found


# ----------------------------------------------------------------------------- imports
@dataclass(frozen=True)
class ImportResult:
    """What an import did: ``added`` rows, ``skipped`` (already present, same values),
    ``already_imported`` (the same file, by SHA-256, was imported before: nothing done)."""

    kind: str
    filename: str
    sha256: str
    rows: int
    added: int
    skipped: int
    already_imported: bool

    def to_dict(self) -> dict:
        return dict(vars(self))


def _read_rows(path, kind: str, serial: str | None):
    name = os.fspath(path)
    where = f"{kind} file {name}"
    try:
        digest = hashlib.sha256(Path(name).read_bytes()).hexdigest()
    except OSError:
        digest = ""  # read_csv_rows says what is wrong
    header_line, header, rows = read_csv_rows(name, where, kind)
    if serial is None and "serial" not in header:
        alt = "" if kind == "robots" else " (or give --serial)"
        raise KinrelError(f"{where}: line {header_line}: expected a 'serial' column{alt}, got {', '.join(header)}")
    out = []
    for lineno, text in rows:
        cells = next(csv.reader([text]))
        if len(cells) != len(header):
            raise KinrelError(f"{where}: line {lineno}: expected {len(header)} fields ({', '.join(header)}), got {len(cells)}")
        rec = {h: c.strip() for h, c in zip(header, cells)}
        if serial is not None:
            if rec.get("serial") and rec["serial"] != serial:
                raise KinrelError(f"{where}: line {lineno}: serial {rec['serial']!r} differs from --serial {serial!r}")
            rec["serial"] = serial
        if not rec.get("serial"):
            raise KinrelError(f"{where}: line {lineno}: expected a serial number, got an empty field")
        out.append((lineno, rec))
    if not out:
        raise KinrelError(f"{where}: expected at least one row after the header, got none")
    return where, digest, out


def _check_monotonic(existing: list[tuple[str, float, int | None]], where: str, serial: str) -> None:
    """Hours must increase with time: ``existing`` (time, hours, line or None for stored rows)."""
    rows = sorted(existing, key=lambda r: (r[0], r[1]))
    for a, b in zip(rows, rows[1:]):
        if b[1] <= a[1]:
            line = b[2] if b[2] is not None else a[2]
            at = f"line {line}: " if line is not None else ""
            raise KinrelError(f"{where}: {at}robot {serial!r}: operating hours must increase with time; "
                              f"{b[1]:g} h at {b[0]} follows {a[1]:g} h at {a[0]}")


def _insert_checks(conn, per_robot: Mapping[int, list[tuple[int | None, dict]]], serial_of: Mapping[int, str],
                   where: str) -> tuple[int, int, list[dict]]:
    """Validate new checks against the stored ones (duplicates, conflicts, hours vs time); rows to insert."""
    from sqlalchemy import select

    new_rows, skipped = [], 0
    for rid, items in per_robot.items():
        stored = {r.hours: dict(r._mapping) for r in conn.execute(
            select(*[checks.c[k] for k in _CHECK_COLS]).where(checks.c.robot_id == rid))}
        kinds = {r["measure_kind"] for r in stored.values()}
        seen: dict[float, tuple[int | None, dict]] = {}
        fresh = []
        for line, row in items:
            at = f"line {line}: " if line is not None else ""
            prev = stored.get(row["hours"]) or (seen[row["hours"]][1] if row["hours"] in seen else None)
            if prev is not None:
                if _same_check(prev, row):
                    skipped += 1
                    continue
                raise Conflict(f"{where}: {at}robot {serial_of[rid]!r} already has a different check at "
                                  f"{row['hours']:g} h (time {prev['time']}); one check per robot and operating hour")
            kinds.add(row["measure_kind"])
            if len(kinds) > 1:
                raise KinrelError(f"{where}: {at}robot {serial_of[rid]!r}: checks mix measures {sorted(kinds)}; "
                                  "give one kind per robot (trace_mm2 or sigma_*_mm, or rp_mm)")
            seen[row["hours"]] = (line, row)
            fresh.append((line, row))
        if fresh:
            _check_monotonic([(r["time"], h, None) for h, r in stored.items()] + [(r["time"], r["hours"], ln) for ln, r in fresh],
                             where, serial_of[rid])
            new_rows.extend({"robot_id": rid, **r} for _, r in fresh)
    return len(new_rows), skipped, new_rows


def _file_known(conn, kind: str, digest: str) -> bool:
    """Whether a file of this kind with this SHA-256 was imported before."""
    from sqlalchemy import select

    return conn.execute(select(imports.c.id).where(imports.c.kind == kind, imports.c.sha256 == digest)).first() is not None


def _record_file(conn, kind: str, path, digest: str, rows: int) -> int:
    """Store an imported file's row (its SHA-256 makes a second import of it add nothing); its id."""
    from sqlalchemy import insert

    return int(conn.execute(insert(imports).values(kind=kind, sha256=digest, filename=os.fspath(path)[-1000:], rows=rows,
                                                   imported=_now())).inserted_primary_key[0])


def _import(engine, path, kind: str, parsed: list, where: str, digest: str, validate, table) -> ImportResult:
    """One file's rows ``(line, serial, row)`` in one transaction: nothing if its SHA-256 is known."""
    from sqlalchemy import insert

    first_line: dict[str, int] = {}
    for ln, s, _ in parsed:
        first_line.setdefault(s, ln)
    with _writer(engine) as conn, conn.begin():
        if _file_known(conn, kind, digest):
            return ImportResult(kind, os.fspath(path), digest, len(parsed), 0, 0, True)
        ids = _robot_ids(conn, first_line, where, first_line, lock=True)
        per: dict[int, list] = {}
        for ln, s, row in parsed:
            per.setdefault(ids[s], []).append((ln, row))
        added, skipped, rows = validate(conn, per, {v: k for k, v in ids.items()}, where)
        iid = _record_file(conn, kind, path, digest, added)
        if "import_id" in table.c:
            for r in rows:
                r["import_id"] = iid
        if rows:
            conn.execute(insert(table), rows)
    return ImportResult(kind, os.fspath(path), digest, len(parsed), added, skipped, False)


def import_checks(engine, path, *, serial: str | None = None) -> ImportResult:
    """Import a CSV of accuracy checks in one transaction (see the module docstring).

    Columns (header row, ``#`` comments): ``serial`` (or the ``serial`` argument), ``time``
    (ISO 8601), ``hours``, and ``trace_mm2``, or ``sigma_x_mm, sigma_y_mm, sigma_z_mm``, or
    ``rp_mm``; ``ap_mm`` optional.
    """
    where, digest, recs = _read_rows(path, "checks", serial)
    parsed = [(ln, r["serial"], check_record(r, f"{where}: line {ln}")) for ln, r in recs]
    return _import(engine, path, "checks", parsed, where, digest, _insert_checks, checks)


def import_iso9283(engine, path, *, serial: str, time, hours: float, pose: str | None = None) -> ImportResult:
    """One accuracy check from an ISO 9283 measurement file (repeated cycles of a pose).

    The check stores the pose's σ per axis (sample standard deviation of the attained
    positions over the cycles, mm; the measure is their squares' sum) and RP
    (:func:`kinrel.measurement.iso9283`). ``pose``: the pose id (default the file's first).
    The file is read by :func:`kinrel.measurement.read_measurements` (see docs/measurement.md).
    """
    import numpy as np

    from kinrel.measurement import iso9283, read_measurements

    name = os.fspath(path)
    where = f"iso9283 file {name}"
    try:
        digest = hashlib.sha256(Path(name).read_bytes()).hexdigest()
    except OSError as exc:
        raise KinrelError(f"{where}: cannot read ({exc.strerror})") from None
    ms = read_measurements(name)
    pid = ms.pose_ids[0] if pose is None else str(pose)
    pm = ms.pose(pid)
    if pm.positions.shape[0] < 2:
        raise KinrelError(f"{where}: pose {pid!r}: expected at least 2 cycles for a standard deviation, got {pm.positions.shape[0]}")
    rep = next(p for p in iso9283(ms).poses if p.pose_id == pid).repeatability
    sig = np.std(pm.positions, axis=0, ddof=1) * 1e3
    rec = {"time": time, "hours": hours, "sigma_x_mm": sig[0], "sigma_y_mm": sig[1], "sigma_z_mm": sig[2],
           "rp_mm": rep.rp * 1e3}
    row = check_record(rec, where)
    return _import(engine, path, "iso9283", [(None, serial, row)], where, digest, _insert_checks, checks)


def _insert_failures(conn, per_robot, serial_of, where) -> tuple[int, int, list[dict]]:
    from sqlalchemy import select

    rows, skipped = [], 0
    for rid, items in per_robot.items():
        stored = {(r.hours, r.component): dict(r._mapping) for r in conn.execute(
            select(failures.c.hours, failures.c.component, failures.c.date, failures.c.accuracy)
            .where(failures.c.robot_id == rid))}
        for line, row in items:
            key = (row["hours"], row["component"])
            prev = stored.get(key)
            if prev is not None:
                if prev["date"] == row["date"] and bool(prev["accuracy"]) == row["accuracy"]:
                    skipped += 1
                    continue
                at = f"line {line}: " if line is not None else ""
                raise Conflict(f"{where}: {at}robot {serial_of[rid]!r} already has a different failure of "
                                  f"{row['component']!r} at {row['hours']:g} h")
            stored[key] = row
            rows.append({"robot_id": rid, **row})
    return len(rows), skipped, rows


def import_failures(engine, path, *, serial: str | None = None) -> ImportResult:
    """Import a CSV of failure events in one transaction.

    Columns: ``serial`` (or the argument), ``date``, ``hours``, ``component`` (optional),
    ``accuracy`` (yes/no, optional), ``type`` (optional; only ``failure`` rows are events,
    other types such as ``censored`` are ignored).
    """
    where, digest, recs = _read_rows(path, "failures", serial)
    parsed = [(ln, r["serial"], failure_record(r, f"{where}: line {ln}")) for ln, r in recs
              if r.get("type", "failure").lower() in ("failure", "")]
    return _import(engine, path, "failures", parsed, where, digest, _insert_failures, failures)


def _one_check(conn, rid: int, serial: str, row: dict) -> bool:
    """Validate one new check with three indexed queries (the API's path); False: already stored."""
    from sqlalchemy import and_, or_, select

    c = checks.c
    prev = conn.execute(select(*[c[k] for k in _CHECK_COLS]).where(c.robot_id == rid, c.hours == row["hours"])).first()
    if prev is not None:
        if _same_check(dict(prev._mapping), row):
            return False
        raise Conflict(f"check: robot {serial!r} already has a different check at {row['hours']:g} h (time {prev.time}); "
                       "one check per robot and operating hour")
    kind = conn.execute(select(c.measure_kind).where(c.robot_id == rid).limit(1)).scalar()
    if kind is not None and kind != row["measure_kind"]:
        raise KinrelError(f"check: robot {serial!r}: checks mix measures {sorted({kind, row['measure_kind']})}; "
                          "give one kind per robot (trace_mm2 or sigma_*_mm, or rp_mm)")
    bad = conn.execute(select(c.time, c.hours).where(c.robot_id == rid, or_(
        and_(c.time < row["time"], c.hours >= row["hours"]), and_(c.time > row["time"], c.hours <= row["hours"]))).limit(1)).first()
    if bad is not None:
        a, b = sorted([(bad.time, bad.hours), (row["time"], row["hours"])])
        raise KinrelError(f"check: robot {serial!r}: operating hours must increase with time; {b[1]:g} h at {b[0]} "
                          f"follows {a[1]:g} h at {a[0]}")
    return True


def post_check(engine, serial: str, record: Mapping) -> dict:
    """Store one check (the API's POST): ``{"stored": True}``, or ``{"stored": False}`` when an
    identical check is already there; a contradicting one raises."""
    from sqlalchemy import insert

    row = check_record(record, "check")
    with _writer(engine) as conn, conn.begin():
        rid = _robot_ids(conn, [serial], "check", lock=True)[serial]
        added = _one_check(conn, rid, serial, row)
        if added:
            conn.execute(insert(checks).values(robot_id=rid, **row))
    return {"serial": serial, "stored": added, "hours": row["hours"]}


def post_failure(engine, serial: str, record: Mapping) -> dict:
    """Store one failure event (the API's POST); identical repeats are not stored twice."""
    from sqlalchemy import insert

    row = failure_record(record, "failure")
    with _writer(engine) as conn, conn.begin():
        ids = _robot_ids(conn, [serial], "failure", lock=True)
        added, _, rows = _insert_failures(conn, {ids[serial]: [(None, row)]}, {ids[serial]: serial}, "failure")
        if rows:
            conn.execute(insert(failures), rows)
    return {"serial": serial, "stored": bool(added), "hours": row["hours"]}


def calibration_record(record: Mapping, where: str) -> dict:
    """Validate one calibration ``{hours, date, reset?, gamma?, note?}`` into its stored row."""
    for key in ("hours", "date"):
        if record.get(key) in (None, ""):
            raise KinrelError(f"{where}: expected a {key!r} value, got none")
    reset = str(record.get("reset") or "total")
    check_choice(reset, f"{where}: reset", _RESETS)
    gamma = record.get("gamma")
    if gamma in (None, ""):
        gamma = None
    else:
        gamma = _number(gamma, f"{where}: gamma", positive=True)
        if gamma > 1:
            raise KinrelError(f"{where}: gamma: expected a reset factor in (0, 1], got {gamma:g}")
    return {"hours": _number(record["hours"], f"{where}: hours"), "date": parse_time(record["date"], f"{where}: date"),
            "reset": reset, "gamma": gamma, "note": _text(record.get("note") or "", f"{where}: note", limit=500)}


def _insert_calibrations(conn, per_robot, serial_of, where, *, repeat_ok: bool = True) -> tuple[int, int, list[dict]]:
    """New calibrations against the stored ones (robot and hours are the key): identical repeats
    are skipped when ``repeat_ok``, different ones (or any repeat otherwise) conflict."""
    from sqlalchemy import select

    rows, skipped = [], 0
    for rid, items in per_robot.items():
        c = calibrations.c
        stored = {r.hours: dict(r._mapping) for r in conn.execute(
            select(c.hours, c.date, c.reset, c.gamma, c.note).where(c.robot_id == rid))}
        for line, row in items:
            prev = stored.get(row["hours"])
            if prev is not None:
                if repeat_ok and all(prev[k] == row[k] for k in ("date", "reset", "gamma", "note")):
                    skipped += 1
                    continue
                at = f"line {line}: " if line is not None else ""
                raise Conflict(f"{where}: {at}robot {serial_of[rid]!r} already has a calibration at {row['hours']:g} h")
            stored[row["hours"]] = row
            rows.append({"robot_id": rid, **row})
    return len(rows), skipped, rows


def import_calibrations(engine, path, *, serial: str | None = None) -> ImportResult:
    """Import a CSV of calibrations in one transaction.

    Columns: ``serial`` (or the argument), ``hours``, ``date`` (ISO 8601), optional ``reset``
    (total or excess), ``gamma`` (measured reset factor in (0, 1]) and ``note``.
    """
    where, digest, recs = _read_rows(path, "calibrations", serial)
    parsed = [(ln, r["serial"], calibration_record(r, f"{where}: line {ln}")) for ln, r in recs]
    return _import(engine, path, "calibrations", parsed, where, digest, _insert_calibrations, calibrations)


def add_calibration(engine, serial: str, *, hours: float, date, reset: str = "total", gamma: float | None = None,
                    note: str = "") -> dict:
    """Record a calibration: the degradation fit restarts from the checks after it."""
    from sqlalchemy import insert

    row = calibration_record({"hours": hours, "date": date, "reset": reset, "gamma": gamma, "note": note}, "calibration")
    with _writer(engine) as conn, conn.begin():
        rid = _robot_ids(conn, [serial], "calibration", lock=True)[serial]
        _insert_calibrations(conn, {rid: [(None, row)]}, {rid: serial}, "calibration", repeat_ok=False)
        conn.execute(insert(calibrations).values(robot_id=rid, **row))
    return {"serial": serial, "hours": row["hours"], "date": row["date"], "reset": row["reset"], "gamma": row["gamma"]}
