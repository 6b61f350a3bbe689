"""``kinrel fleet ...``: a fleet of robots in a database: checks, failures, calibrations, status, forecasts."""
from __future__ import annotations

import sys


def register(sub) -> None:
    p = sub.add_parser(
        "fleet",
        help="fleet monitoring: robots' checks and failures in a database, R(t) and recalibration alerts",
        description="Keep many robots' accuracy checks, failures and calibrations in a database (SQLite file or "
        "postgresql://... URL) and compute each robot's R(t), next recalibration and alerts (docs/fleet.md).",
    )
    fs = p.add_subparsers(dest="fleet_command", metavar="ACTION", parser_class=type(p))
    fs.required = True

    def action(name, help_, func):
        a = fs.add_parser(name, help=help_, description=help_)
        a.add_argument("db", metavar="DB", help="SQLite file or database URL (sqlite:///f.db, postgresql://user@host/db)")
        a.add_argument("--json", action="store_true", help="print JSON")
        a.set_defaults(func=_guard(func))
        return a

    action("init", "create the fleet database, or migrate it to the newest schema", _init)
    a = action("add-robot", "register a robot (a study file gives its R(t); a catalogue name or URDF only its checks)",
               _add_robot)
    a.add_argument("--serial", required=True)
    g = a.add_mutually_exclusive_group(required=True)
    g.add_argument("--study", metavar="STUDY.toml", help="study file: robot, errors, targets, tolerance, [degradation]")
    g.add_argument("--model", metavar="NAME|URDF", help="catalogue robot name or URDF file (no R(t) without a study)")
    a.add_argument("--cell", default="")
    a.add_argument("--commissioned", required=True, metavar="DATE", help="commissioning date (ISO 8601)")
    a = action("import-robots", "register the robots of a CSV (serial, commissioned, optional cell and study or model "
               "per row; one transaction; the same file twice adds nothing)", _import_robots)
    a.add_argument("file", metavar="FILE.csv")
    g = a.add_mutually_exclusive_group()
    g.add_argument("--study", metavar="STUDY.toml", help="study file for the rows without a study or model column")
    g.add_argument("--model", metavar="NAME|URDF", help="catalogue robot or URDF for the rows without a study or model")
    for name, what in (("import-checks", "accuracy checks"), ("import-failures", "failure events"),
                       ("import-calibrations", "calibrations (serial, hours, date, optional reset, gamma, note)")):
        a = action(name, f"import a CSV of {what} (one transaction; the same file twice adds nothing)",
                   {"import-checks": _import_checks, "import-failures": _import_failures,
                    "import-calibrations": _import_calibrations}[name])
        a.add_argument("file", metavar="FILE.csv")
        a.add_argument("--serial", help="the robot, when the file has no serial column")
        if name == "import-checks":
            a.add_argument("--iso9283", action="store_true",
                           help="FILE is an ISO 9283 measurement file (cycles of a pose): one check with its sigma per "
                           "axis and RP; needs --serial, --time, --hours")
            a.add_argument("--time", help="with --iso9283: the check's date-time (ISO 8601)")
            a.add_argument("--hours", type=float, help="with --iso9283: operating hours at the check")
            a.add_argument("--pose", help="with --iso9283: the pose id (default the file's first)")
    a = action("calibrated", "record a calibration (the degradation fit restarts after it)", _calibrated)
    a.add_argument("--serial", required=True)
    a.add_argument("--hours", type=float, required=True, help="operating hours at the calibration")
    a.add_argument("--date", required=True, help="date (ISO 8601)")
    a.add_argument("--reset", default="total", help="what was reset: total (default) or excess")
    a.add_argument("--gamma", type=float, default=None, help="measured reset factor in (0, 1] (kept with the record)")
    a.add_argument("--note", default="")
    for name, help_, func in (("status", "every robot's state and alerts, most urgent first", _status),
                              ("forecast", "R(t) with its forecast band per robot and target", _forecast)):
        a = action(name, help_, func)
        a.add_argument("--serial", action="append", default=None, help="only this robot; repeatable")
        a.add_argument("--r-min", type=float, default=None, help="required reliability (default: each study's r_min)")
        a.add_argument("--within-h", type=float, default=1000.0,
                       help="forecast trigger: R < R_min within this many operating hours of the last check (default 1000)")
        if name == "status":
            a.add_argument("--growth-limit", type=float, default=0.2,
                           help="the paper's trigger: relative growth of sigma^2 since calibration (default 0.2)")
        else:
            a.add_argument("--points", type=int, default=41, help="points of each R(t) curve (default 41)")
            a.add_argument("--workers", type=int, default=None, help="run on a local Dask cluster of N workers")
            a.add_argument("--scheduler", default=None, help="run on an existing Dask scheduler (tcp://host:port)")


def _guard(func):
    def run(args) -> int:
        from sqlalchemy.exc import SQLAlchemyError

        from kinrel._core.validation import KinrelError

        try:
            return func(args)
        except SQLAlchemyError as exc:
            text = str(getattr(exc, "orig", None) or exc).strip().splitlines()
            raise KinrelError(f"db: {text[0] if text else type(exc).__name__}") from None
    return run


def _emit(args, obj, text: str) -> int:
    from kinrel._core.jsonio import dump_json

    if args.json:
        dump_json(obj)
    else:
        print(text)
    return 0


def _init(args) -> int:
    from kinrel.fleet.store import init_db

    r = init_db(args.db)
    was = "created" if r["revision_before"] is None else (
        "already at the newest schema" if r["revision_before"] == r["revision"] else f"migrated from {r['revision_before']}")
    return _emit(args, r, f"fleet database {r['url']}: {was} (schema {r['revision']})")


def _add_robot(args) -> int:
    from kinrel.fleet.store import add_robot, open_db

    r = add_robot(open_db(args.db), serial=args.serial, commissioned=args.commissioned, model=args.model,
                  study=args.study, cell=args.cell)
    tg = f", targets {', '.join(r['targets'])}" if r["targets"] else ""
    return _emit(args, r, f"robot {r['serial']} added ({r['model_kind']} {r['model']}{tg})")


def _import(args, kind) -> int:
    from kinrel._core.validation import KinrelError
    from kinrel.fleet.store import import_calibrations, import_checks, import_failures, import_iso9283, import_robots, open_db

    if kind == "robots":
        r = import_robots(open_db(args.db), args.file, study=args.study, model=args.model)
    elif kind == "checks" and args.iso9283:
        if args.serial is None or args.time is None or args.hours is None:
            raise KinrelError("--iso9283: give the check's --serial, --time and --hours")
        r = import_iso9283(open_db(args.db), args.file, serial=args.serial, time=args.time, hours=args.hours,
                           pose=args.pose)
    else:
        fn = {"checks": import_checks, "failures": import_failures, "calibrations": import_calibrations}[kind]
        r = fn(open_db(args.db), args.file, serial=args.serial)
    if r.already_imported:
        text = f"{args.file}: already imported (same SHA-256); nothing added"
    else:
        text = f"{args.file}: {r.added} {kind} added, {r.skipped} already present"
    return _emit(args, r.to_dict(), text)


def _import_checks(args) -> int:
    return _import(args, "checks")


def _import_failures(args) -> int:
    return _import(args, "failures")


def _import_robots(args) -> int:
    return _import(args, "robots")


def _import_calibrations(args) -> int:
    return _import(args, "calibrations")


def _calibrated(args) -> int:
    from kinrel.fleet.store import add_calibration, open_db

    r = add_calibration(open_db(args.db), args.serial, hours=args.hours, date=args.date, reset=args.reset,
                        gamma=args.gamma, note=args.note)
    return _emit(args, r, f"robot {r['serial']}: calibration at {r['hours']:g} h ({r['date'][:10]}) recorded")


def _status(args) -> int:
    from kinrel.fleet.compute import fleet_status
    from kinrel.fleet.store import open_db

    st = fleet_status(open_db(args.db), growth_limit=args.growth_limit, within_h=args.within_h, r_min=args.r_min,
                      serials=args.serial)
    if args.json:
        return _emit(args, st.to_dict(), "")
    n_alert = sum(1 for r in st.robots if r.alerts)
    print(f"{len(st.robots)} robots, {n_alert} with alerts (computed in {st.elapsed_s:.2f} s)")
    print(f"{'serial':<14} {'cell':<10} {'hours':>9} {'growth':>7} {'next recal. h':>21} {'date':>10}  alerts")
    for r in st.robots:
        g = "" if r.growth is None else f"{100 * r.growth:.0f} %"
        nh = "" if r.next_recalibration_h is None else f"{r.next_recalibration_h:,.0f}" + (" overdue" if r.overdue else "")
        hrs = "" if r.last_hours is None else f"{r.last_hours:,.0f}"
        al = "; ".join(a.message for a in r.alerts) or ("; ".join(r.notes) if r.notes else "-")
        print(f"{r.serial:<14} {r.cell[:10]:<10} {hrs:>9} {g:>7} {nh:>21} {r.next_recalibration_date or '':>10}  {al}")
    if st.shared_intensity is not None:
        print("failures: " + st.shared_intensity.conclusion())
    for n in st.notes:
        print("note: " + n)
    return 0


def _forecast(args) -> int:
    from kinrel._core.validation import KinrelError
    from kinrel.fleet.compute import fleet_forecast
    from kinrel.fleet.store import open_db
    from kinrel.workspace import Execution

    if args.points < 2:
        raise KinrelError(f"--points: expected at least 2, got {args.points}")
    ex = Execution(workers=args.workers, scheduler=args.scheduler)
    fcs, skipped = fleet_forecast(open_db(args.db), serials=args.serial, r_min=args.r_min, within_h=args.within_h,
                                  n_times=args.points, execution=ex)
    if args.json:
        return _emit(args, {"robots": [f.to_dict() for f in fcs], "without_forecast": skipped}, "")
    for f in fcs:
        print(f"{f.serial}: R_min = {f.r_min:g}, from {f.times[0]:,.0f} h to {f.times[-1]:,.0f} h")
        for j, name in enumerate(f.targets):
            c = f.crossing_h[j]
            cross = f"stays above R_min to {f.times[-1]:,.0f} h" if c != c else f"below R_min at {c:,.0f} h"
            print(f"  {name:<12} R = {f.reliability[j, 0]:.4f} -> {f.reliability[j, -1]:.4f} "
                  f"[{f.lower[j, -1]:.4f}, {f.upper[j, -1]:.4f}]   {cross}")
    if skipped:
        print(f"no forecast (see `kinrel fleet status`): {', '.join(skipped)}", file=sys.stderr)
    return 0
