"""``kinrel fleet ...`` end to end on the example fleet (examples/fleet, SYNTHETIC), through ``kinrel.cli.main``."""
from __future__ import annotations

import csv
import json

import pytest

from kinrel.cli import main
from test_fleet_store import ROOT

EX = ROOT / "examples" / "fleet"


def _rows(name):
    with open(EX / name, encoding="utf-8") as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_the_documented_example_runs(tmp_path, capsys):
    db = str(tmp_path / "fleet.db")
    assert _run(capsys, "fleet", "init", db)[0] == 0
    code, out, _ = _run(capsys, "fleet", "import-robots", db, str(EX / "robots.csv"), "--study", str(EX / "lrmate_cell.toml"),
                        "--json")
    assert code == 0 and json.loads(out)["added"] == len(_rows("robots.csv"))
    code, out, _ = _run(capsys, "fleet", "import-calibrations", db, str(EX / "calibrations.csv"), "--json")
    assert code == 0 and json.loads(out)["added"] == len(_rows("calibrations.csv"))
    # one at a time, as add-robot / calibrated do, gives the same fleet (checked on a second database)
    db1 = str(tmp_path / "one_by_one.db")
    assert _run(capsys, "fleet", "init", db1)[0] == 0
    for r in _rows("robots.csv"):
        code, out, _ = _run(capsys, "fleet", "add-robot", db1, "--serial", r["serial"], "--cell", r["cell"],
                            "--commissioned", r["commissioned"], "--study", str(EX / "lrmate_cell.toml"), "--json")
        assert code == 0 and json.loads(out)["targets"] == ["compact", "medium", "extended"]
    for c in _rows("calibrations.csv"):
        assert _run(capsys, "fleet", "calibrated", db1, "--serial", c["serial"], "--hours", c["hours"], "--date", c["date"])[0] == 0
    from kinrel.fleet.records import load_fleet
    from kinrel.fleet.store import open_db

    def _robots(url):
        return [(x.serial, x.cell, x.commissioned, x.model, [(c["hours"], c["date"]) for c in x.calibrations])
                for x in load_fleet(open_db(url)).robots]
    assert _robots(db) == _robots(db1)
    code, out, _ = _run(capsys, "fleet", "import-checks", db, str(EX / "checks.csv"), "--json")
    assert code == 0 and json.loads(out)["added"] == len(_rows("checks.csv"))
    code, out, _ = _run(capsys, "fleet", "import-checks", db, str(EX / "checks.csv"), "--json")
    assert json.loads(out)["already_imported"] is True
    assert _run(capsys, "fleet", "import-failures", db, str(EX / "failures.csv"))[0] == 0
    code, out, _ = _run(capsys, "fleet", "status", db, "--json")
    doc = json.loads(out)  # strict JSON (json.loads refuses NaN only with parse_constant; check below)
    assert code == 0 and doc["n_robots"] == len(_rows("robots.csv"))
    assert "NaN" not in out and "Infinity" not in out
    urgent = [bool(r["alerts"]) for r in doc["robots"]]
    assert urgent == sorted(urgent, reverse=True)
    for r in doc["robots"]:
        for a in r["alerts"]:
            assert a["kind"] in ("growth", "forecast", "below") and a["message"]
    overdue = [r["serial"] for r in doc["robots"]
               if r["next_recalibration_h"] is not None and r["next_recalibration_h"] <= r["last_hours"]]
    assert [r["serial"] for r in doc["robots"] if r["overdue"]] == overdue
    assert 0 < len(overdue) < len(doc["robots"])  # the example has both
    code, out, _ = _run(capsys, "fleet", "status", db)
    assert code == 0 and "robots" in out.splitlines()[0]
    assert sorted(line.split()[0] for line in out.splitlines()[2:] if " overdue " in line) == sorted(overdue)
    from kinrel.fleet.compute import fleet_status
    from kinrel.fleet.pages import fleet_page

    page = fleet_page(fleet_status(open_db(db)))
    assert page.count('class="alert overdue"') == len(overdue)
    code, out, _ = _run(capsys, "fleet", "forecast", db, "--serial", "EX-0001", "--points", "5", "--json")
    fc = json.loads(out)["robots"][0]
    assert fc["serial"] == "EX-0001" and len(fc["times_h"]) == 5 and len(fc["targets"]) == 3
    code, out, _ = _run(capsys, "fleet", "forecast", db, "--serial", "EX-0001", "--points", "5")
    lines = out.splitlines()[1:]
    assert code == 0 and len(lines) == 3
    for line, t in zip(lines, fc["targets"]):  # the text says what the JSON says
        name, c = t["name"], t["time_below_r_min_h"]
        assert name in line
        assert (f"below R_min at {c:,.0f} h" in line) if c is not None else ("stays above R_min to" in line)


@pytest.mark.parametrize("argv, match", [
    (["fleet", "status", "{tmp}/missing.db"], "kinrel fleet init"),
    (["fleet", "add-robot", "{db}", "--serial", "A", "--model", "nope", "--commissioned", "2024-01-01"], "robot"),
    (["fleet", "import-checks", "{db}", "{tmp}/none.csv"], "file not found"),
    (["fleet", "calibrated", "{db}", "--serial", "Q", "--hours", "1", "--date", "2024-01-01"], "unknown robot"),
    (["fleet", "forecast", "{db}", "--points", "1"], "--points"),
    (["fleet", "init", "mysql://x/y"], "db:"),
])
def test_errors_are_one_line_and_exit_2(tmp_path, capsys, argv, match):
    db = str(tmp_path / "f.db")
    assert main(["fleet", "init", db]) == 0
    capsys.readouterr()
    code, out, err = _run(capsys, *[a.format(tmp=tmp_path, db=db) for a in argv])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kinrel: error: ") and match in lines[0], err
