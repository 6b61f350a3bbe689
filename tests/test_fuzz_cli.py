"""Every sub-command on bad input: one ``error:`` line and exit 2; never a traceback, a hang, a
partial output file or a changed input (issue 16).

Three layers:

* the issue's cases as a table (``fuzz_support.CASES``), run in this process through
  ``kinrel.cli.main`` under an alarm; those that could hang inside compiled code in a child
  process with a timeout (the real exit code);
* hypothesis strategies: study files (a valid study with values replaced by values of other
  types, sizes and signs), CSV files (text and bytes) given to every command that reads one,
  and argument lists (every option of every sub-command given a hostile value);
* ``--json`` outputs read by a strict parser that refuses NaN and Infinity.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fuzz_support as fz
from kinrel.cli import _COMMANDS, build_parser, main

FUZZ = settings(max_examples=int(os.environ.get("KINREL_FUZZ_EXAMPLES", "10")), deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def strict_json(text: str):
    """``json.loads`` that refuses the non-JSON constants NaN, Infinity, -Infinity."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _work():
    return Path(tempfile.mkdtemp(prefix="kinrel-fuzz-"))


# ------------------------------------------------------------------------------ the table
@pytest.mark.parametrize("cid,argv,files", fz.CASES, ids=[c[0] for c in fz.CASES])
def test_issue_case_is_a_clear_error(cid, argv, files, tmp_path):
    args = fz.materialise(tmp_path, argv, files)
    run = fz.classify_subprocess if cid in fz.SUBPROCESS else fz.classify
    o = run(args, tmp_path, timeout=120)
    assert o.kind == "clear", f"{cid}: {o.kind} {o.detail}\n{o.err[-2000:]}"
    line = [ln for ln in o.err.splitlines() if "error:" in ln][0]
    assert len(line) < 1000, "an error line quotes at most a bounded part of the input"
    assert "root:x:0" not in o.err  # a file of the wrong format is not echoed (accuracy_checks = /etc/passwd)


COMMANDS = sorted(c.replace("_", "-") for c in _COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_on_a_missing_file(command, tmp_path):
    """Each sub-command of ``_COMMANDS`` (new ones included) given a file that is not there."""
    o = fz.classify([command, str(tmp_path / "missing.toml"), str(tmp_path / "missing.csv")], tmp_path, timeout=60)
    assert o.kind == "clear", f"{command}: {o.kind} {o.detail}\n{o.err[-2000:]}"


# ------------------------------------------------------------------------------ strategies
#: for each sub-command: the positional arguments of a valid call ({P}, {LOG}, ... as in fuzz_support)
COMMAND_ARGS = {
    "robots": [],
    "fk": ["planar_2r", "0.1", "0.2"],
    "ik": ["fanuc_lrmate200id7l", "0.5", "0.1", "0.4", "3.14159", "0", "0"],
    "assess": ["{P}"],
    "map": ["{M}"],
    "best": ["{P}"],
    "trajectory": ["{T}", "--points", "2", "--no-operation"],
    "forecast": ["{s}"],
    "weibull": ["{LOG}"],
    "nhpp": ["{LOG}"],
    "iso9283": ["{c}"],
    "compare": ["{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01"],
    "fit-errors": ["{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01"],
    "calibrate": ["planar_2r", "{c}"],
    "report": ["{P}", "--methods", "analytic", "--cloud-samples", "0"],
    "sensitivity": ["{P}", "--samples", "2000"],
}


def _options(command: str) -> list[str]:
    """The long options of a sub-command, read from its parser (so new options are fuzzed too)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    p = sub.choices[command]
    skip = {"--help", "--workers", "--scheduler", "--resume"}  # --workers starts a cluster: not a bad-input case
    return sorted(o for a in p._actions for o in a.option_strings if o.startswith("--") and o not in skip)


HOSTILE = st.sampled_from(["-1", "0", "nan", "inf", "-inf", "1e308", "-1e308", "1e23", "abc", "", " ", "1,2",
                           "\x00", "é", "../../etc/passwd", "/proc/self/x", "/dev/null", "9" * 400, "0.5", "2", "1"])


@st.composite
def hostile_argv(draw):
    command = draw(st.sampled_from(COMMANDS))
    options = _options(command)
    picked = draw(st.lists(st.sampled_from(options), min_size=1, max_size=3, unique=True)) if options else []
    argv = [command, *COMMAND_ARGS.get(command, ["{P}"])]  # a new command: its study as the positional
    for opt in picked:
        argv += [opt, draw(HOSTILE)]
    return argv


def _check(argv, work: Path, *, files=None, timeout=120):
    args = fz.materialise(work, argv, files or {})
    o = fz.classify(args, work, timeout=timeout)
    assert o.kind != "traceback", f"{args}: {o.detail}\n{o.err[-2000:]}"
    assert o.kind != "hang", f"{args}: ran past {timeout} s"
    assert not o.inputs_changed, f"{args}: changed {o.inputs_changed}"
    if o.rc != 0:
        lines = [ln for ln in o.err.splitlines() if "error:" in ln]
        assert o.rc in (2, 3), f"{args}: exit {o.rc}\n{o.err[-2000:]}"
        if o.rc == 2:
            assert len(lines) == 1, f"{args}: {o.err[-2000:]}"
            assert not o.files_left, f"{args}: left {o.files_left}"
    return o


@FUZZ
@given(argv=hostile_argv())
def test_hostile_options_never_crash(argv):
    work = _work()
    try:
        files = {"s.toml": fz.PLANAR + fz.DEGR.replace("CHECKS", str(fz.EXAMPLES / "accuracy_checks_synthetic.csv")),
                 "c.csv": "pose_id,x,y,z\nP1,1,2,3\nP1,1.1,2,3\nP1,1,2.1,3\n"}
        if argv[0] == "calibrate":
            files["c.csv"] = "j1,j2,x,y\n" + "".join(f"{0.1 * k},{0.2 * k},{0.3 + 0.01 * k},{0.1 + 0.02 * k}\n"
                                                       for k in range(8))
        _check(argv, work, files=files)
    finally:
        shutil.rmtree(work, ignore_errors=True)


# a valid study and the places values can be swapped: (old text, replacement strategy)
VALUE = st.one_of(st.integers(-10**30, 10**30).map(str), st.floats(allow_nan=False, allow_infinity=False).map(repr),
                  st.sampled_from(["nan", "inf", "-inf", "true", '"x"', '"theta_1"', "[]", "[1]", "[[1, 2], [3]]", "{}",
                                   "{a = 1}", '"' + "y" * 5000 + '"', "[" * 50 + "]" * 50, '"/etc/passwd"',
                                   "1979-05-27", '"mechanical"']))
SLOTS = ['name = "planar_2r"', "a_1 = 0.2", "theta_2 = 0.07", 'name = "A"', "joints_deg = [40, 35]",
         'type = "cylinder"', "radius_mm = 0.7", '"p"']


@st.composite
def bad_study(draw):
    text = fz.PLANAR
    for slot in draw(st.lists(st.sampled_from(SLOTS), min_size=1, max_size=3, unique=True)):
        key, sep, _ = slot.partition(" = ")
        value = draw(VALUE)
        text = text.replace(slot, f"{key} = {value}" if sep else value, 1)
    extra = draw(st.sampled_from(["", "[tool]\nposition_mm = 5\n", "[map]\nsize = \"big\"\n", "[errors]\nper_move = 3\n",
                                  "[degradation]\nshape = -1\n", "[estimator]\nmethod = \"nope\"\n",
                                  "[tolerance.orientation]\ntype = \"cone\"\nmax_tilt_mm = 1\n"]))
    return text + "\n" + extra


@FUZZ
@given(study=bad_study(), command=st.sampled_from(["assess", "best", "map", "report", "forecast", "fk", "ik"]))
def test_generated_studies(study, command):
    work = _work()
    try:
        argv = {"assess": ["assess", "{s}"], "best": ["best", "{s}"], "map": ["map", "{s}", "--size", "2", "2"],
                "report": ["report", "{s}", "--methods", "analytic", "--cloud-samples", "0", "-o", "{D}/r.html"],
                "forecast": ["forecast", "{s}"], "fk": ["fk", "{s}", "0.1", "0.2"],
                "ik": ["ik", "{s}", "0.4", "0.3", "0", "0", "0", "0"]}[command]
        _check(argv, work, files={"s.toml": study})
    finally:
        shutil.rmtree(work, ignore_errors=True)


CSV_TEXT = st.one_of(
    st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=300),
    st.lists(st.lists(st.sampled_from(["1", "-1", "0", "nan", "inf", "1e308", "x", "", '"', "F", "failure", "end",
                                       "P1", "2024-01-01", "hours", "type", "x", "y", "z", "#"]),
                      min_size=1, max_size=6), min_size=1, max_size=12)
    .map(lambda rows: "\n".join(",".join(r) for r in rows) + "\n"),
)
CSV_BYTES = st.one_of(CSV_TEXT.map(lambda s: s.encode("utf-8")), st.binary(max_size=300))


@FUZZ
@given(content=CSV_BYTES, command=st.sampled_from(["fk", "ik", "weibull", "nhpp", "iso9283", "compare", "fit-errors",
                                                    "calibrate", "forecast", "report"]))
def test_generated_csv_files(content, command):
    work = _work()
    try:
        argv = {"fk": ["fk", "planar_2r", "--csv", "{c}"], "ik": ["ik", "planar_2r", "--csv", "{c}"],
                "weibull": ["weibull", "{c}"], "nhpp": ["nhpp", "{c}"], "iso9283": ["iso9283", "{c}"],
                "compare": ["compare", "{P}", "{c}", "--target", "A", "--noise-mm", "0.01"],
                "fit-errors": ["fit-errors", "{P}", "{c}", "--target", "A", "--noise-mm", "0.01"],
                "calibrate": ["calibrate", "planar_2r", "{c}"], "forecast": ["forecast", "{s}"],
                "report": ["report", "{P}", "--methods", "analytic", "--cloud-samples", "0", "--failure-log", "{c}",
                           "-o", "{D}/r.html"]}[command]
        files = {"c.csv": content, "s.toml": fz.PLANAR + fz.DEGR.replace("CHECKS", "c.csv")}
        _check(argv, work, files=files)
    finally:
        shutil.rmtree(work, ignore_errors=True)


# ------------------------------------------------------------------------------ strict JSON
JSON_RUNS = [
    ["robots", "--json"],
    ["fk", "planar_2r", "0.1", "0.2", "--json"],
    ["ik", "fanuc_lrmate200id7l", "0.5", "0.1", "0.4", "3.14159", "0", "0", "--json"],
    ["assess", "{P}", "--json"],
    ["assess", "{P}", "--method", "sorm", "--json"],
    ["assess", "{P}", "--method", "mc", "--samples", "2000", "--json"],
    ["map", "{M}", "--json"],
    ["best", "{P}", "--json"],
    ["weibull", "{LOG}", "--json"],
    ["nhpp", "{LOG}", "--json"],
    ["compare", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--json"],
    ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--json"],
    ["sensitivity", "{P}", "--samples", "2000", "--json"],
]


@pytest.mark.parametrize("argv", JSON_RUNS, ids=[" ".join(a[:3]) for a in JSON_RUNS])
def test_json_output_is_strict_json(argv, tmp_path):
    args = fz.materialise(tmp_path, argv, {})
    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            rc = main(args)
    finally:
        os.chdir(cwd)
    assert rc == 0, err.getvalue()
    strict_json(out.getvalue())


def test_strict_parser_refuses_nan():
    with pytest.raises(ValueError):
        strict_json('{"a": NaN}')
    assert strict_json('{"a": null}') == {"a": None}
