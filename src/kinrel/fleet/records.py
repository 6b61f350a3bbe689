"""Reading the fleet database: every robot with its targets, checks, failures and calibrations.

One query a table (not one a robot), rows as plain dicts sorted by operating hours: what
:mod:`kinrel.fleet.compute` and the dashboard read.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Iterable

from kinrel.fleet.schema import calibrations, checks, failures, robots, targets
from kinrel.fleet.store import UnknownRobot

__all__ = ["RobotData", "FleetData", "load_fleet"]


@dataclass(frozen=True, eq=False)
class RobotData:
    """Everything stored about one robot (rows as dicts, sorted by hours)."""

    serial: str
    model: str
    model_kind: str
    cell: str
    commissioned: str
    study_path: str | None
    study_toml: str | None
    targets: tuple
    checks: tuple
    failures: tuple
    calibrations: tuple


@dataclass(frozen=True, eq=False)
class FleetData:
    robots: tuple[RobotData, ...]

    def robot(self, serial: str) -> RobotData:
        for r in self.robots:
            if r.serial == serial:
                return r
        raise UnknownRobot(f"serial: unknown robot {serial!r}; the fleet has {len(self.robots)} robot(s)")


def load_fleet(engine, serials: Iterable[str] | None = None) -> FleetData:
    """Read the robots (all, or those named) and their rows: one query a table."""
    from sqlalchemy import select

    with engine.connect() as conn:
        q = select(robots).order_by(robots.c.serial)
        wanted = None if serials is None else sorted(set(serials))
        if wanted is not None:
            q = q.where(robots.c.serial.in_(wanted))
        rrows = [dict(r._mapping) for r in conn.execute(q)]
        if wanted is not None and len(rrows) != len(wanted):
            have = {r["serial"] for r in rrows}
            raise UnknownRobot(f"serial: unknown robot {[s for s in wanted if s not in have][0]!r}")
        by_id = {r["id"]: {"t": [], "c": [], "f": [], "k": []} for r in rrows}

        def gather(table, key, cols, order):
            q = select(table.c.robot_id, *[table.c[c] for c in cols]).order_by(table.c.robot_id, *[table.c[o] for o in order])
            if wanted is not None:
                q = q.where(table.c.robot_id.in_(list(by_id)))
            for r in conn.execute(q):
                m = r._mapping
                if m["robot_id"] in by_id:
                    by_id[m["robot_id"]][key].append({c: m[c] for c in cols})

        gather(targets, "t", ("name", "q_rad"), ("id",))
        gather(checks, "c", ("time", "hours", "measure", "measure_kind", "sigma_x_mm", "sigma_y_mm", "sigma_z_mm",
                             "rp_mm", "ap_mm"), ("hours",))
        gather(failures, "f", ("hours", "date", "component", "accuracy"), ("hours",))
        gather(calibrations, "k", ("hours", "date", "reset", "gamma", "note"), ("hours",))
    out = []
    for r in rrows:
        g = by_id[r["id"]]
        tg = tuple({"name": t["name"], "q": json.loads(t["q_rad"])} for t in g["t"])
        out.append(RobotData(r["serial"], r["model"], r["model_kind"], r["cell"], r["commissioned"], r["study_path"],
                             r["study_toml"], tg, tuple(g["c"]), tuple(g["f"]), tuple(g["k"])))
    return FleetData(tuple(out))
