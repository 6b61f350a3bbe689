"""``kinrel demo [DIR]``: the packaged demo files, written where the user asks, never over their edits.

Also the first-hour messages of issue 14: errors that name the way out, and the assess
baseline line that says what it means.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kinrel import KinrelError
from kinrel.cli import main
from kinrel.cli.demo import DEMO_FILES, demo_data_dir, write_demo_files

ROOT = Path(__file__).resolve().parents[1]


def test_packaged_demo_files_are_the_examples():
    # one copy: kinrel/_demo holds the files of examples/ (links in a checkout, real files in a wheel)
    data = demo_data_dir()
    for name in DEMO_FILES:
        assert (data / name).read_bytes() == (ROOT / "examples" / name).read_bytes(), name
        assert b"\x00" not in (data / name).read_bytes()


def test_write_demo_files_creates_keeps_and_refuses(tmp_path):
    d = tmp_path / "new" / "demo"
    paths = write_demo_files(d)
    assert [p.name for p in paths] == list(DEMO_FILES)
    for p in paths:
        assert p.read_bytes() == (ROOT / "examples" / p.name).read_bytes()
    assert write_demo_files(d) == paths  # same content: kept, no error
    paths[1].write_text("hours,type\n1,failure\n")
    with pytest.raises(KinrelError, match="exists and differs.*choose another DIR or remove the file"):
        write_demo_files(d)
    assert paths[1].read_text() == "hours,type\n1,failure\n"  # the user's edit survives
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(KinrelError, match="expected a directory"):
        write_demo_files(f)


def test_kinrel_demo_no_run_prints_a_report_command(tmp_path, capsys):
    d = tmp_path / "d"
    assert main(["demo", str(d), "--no-run"]) == 0
    out = capsys.readouterr().out
    assert f"kinrel report {d / DEMO_FILES[0]}" in out and "--r-min 0." in out and "--failure-log" in out
    assert sorted(p.name for p in d.iterdir()) == sorted(DEMO_FILES)


def test_kinrel_demo_on_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "f.txt"
    f.write_text("x")
    assert main(["demo", str(f), "--no-run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kinrel: error: DIR:") and err.count("\n") == 1


def test_lives_log_read_as_repairable_names_kind_lives(tmp_path, capsys):
    # component lives with suspensions interleaved (ages increasing, so only the censoring rule trips)
    log = tmp_path / "lives.csv"
    log.write_text("hours,type\n80,failure\n120,censored\n200,failure\n300,censored\n450,failure\n")
    for cmd in ("weibull", "nhpp"):
        assert main([cmd, str(log)]) == 2
        err = capsys.readouterr().err
        assert "censored row" in err and "--kind lives" in err, err
    assert main(["weibull", str(log), "--kind", "lives"]) == 0


def test_lifetime_messages_name_the_way_out(tmp_path):
    from kinrel.lifetime import read_failure_log

    log = tmp_path / "none.csv"
    log.write_text("hours,type\n10,censored\n")
    with pytest.raises(KinrelError, match="a failure row's type is failure"):
        read_failure_log(log)
    log.write_text("hours,type,accuracy\n10,failure,false\n20,failure,no\n")
    with pytest.raises(KinrelError, match="set the 'accuracy' column to true"):
        read_failure_log(log).accuracy_only()


def test_assess_baseline_line_says_what_it_is(capsys):
    assert main(["assess", str(ROOT / "examples" / "planar_2r_table9.toml"), "--method", "mc", "--samples", "20000",
                 "--baselines"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if "stack-up" in x]
    assert len(lines) == 1 and "not a probability" in lines[0], lines


def test_compare_model_symmetry_is_relative_to_scale():
    from kinrel.measurement import compare_model

    rng = np.random.default_rng(1)
    X = rng.standard_normal((50, 3)) * 1e-4
    M = np.diag([1e-8, 2e-8, 3e-8])
    M[0, 1], M[1, 0] = 1e-25, 1.0000001e-25  # rounding-level asymmetry of a rotated covariance
    assert compare_model(X, M).model_cov[0, 1] == pytest.approx(1e-25)
    M[0, 1] = 1e-9  # a real asymmetry
    with pytest.raises(KinrelError, match="symmetric"):
        compare_model(X, M)
