"""Running kinrel's CLI on bad input and classifying what happened (used by tests/test_fuzz_*.py).

:func:`classify` calls ``kinrel.cli.main`` in this process under a wall-clock alarm and
returns one of

* ``"clear"``: exit 2, exactly one ``error:`` line on stderr, no traceback;
* ``"traceback"``: an exception other than SystemExit escaped ``main`` (or a traceback was printed);
* ``"hang"``: the alarm fired (the command ran past its time);
* ``"silent"``: anything else (exit 0 on bad input, a partial output file, a changed input).

``python tests/fuzz_support.py`` prints the counts of the issue-16 case table.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import os
import signal
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

PLANAR = """
[study]
name = "p"

[robot]
name = "planar_2r"

[errors.sigma_mm]
a_1 = 0.2
a_2 = 0.2

[errors.sigma_deg]
theta_1 = 0.05
theta_2 = 0.07

[[targets]]
name = "A"
joints_deg = [40, 35]

[[targets]]
name = "B"
joints_deg = [-60, 110]

[[targets]]
name = "C"
joints_deg = [150, -80]

[tolerance.position]
type = "cylinder"
radius_mm = 0.7
"""

MAP = PLANAR + """
[map]
type = "joints"
reference = "A"
joints = [1, 2]
range_deg = [[0, 60], [20, 60]]
size = [3, 3]
"""

TRAJ = (EXAMPLES / "fanuc_lrmate200id7l_trajectory.toml").read_text().replace("points = 500", "points = 4")

DEGR = """
[degradation]
shape = 1.18
scale_h = 9200
accuracy_checks = "CHECKS"
gamma = 0.85
reset = "total"
r_min = 0.80
horizon_h = 20000
"""

LOG = (EXAMPLES / "failure_log_synthetic.csv").read_text()
CHECKS = (EXAMPLES / "accuracy_checks_synthetic.csv").read_text()
MEAS = "x,y,z\n" + "".join(f"{400 + 0.001 * k:.4f},{300 - 0.002 * k:.4f},0\n" for k in range(12))


class _Hang(BaseException):
    pass


@dataclass
class Outcome:
    kind: str
    rc: object
    out: str
    err: str
    detail: str = ""
    files_left: list = field(default_factory=list)
    inputs_changed: list = field(default_factory=list)


def _digest(p: Path):
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None


def _listing(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def classify(argv, workdir: Path, *, timeout: float = 60.0, expect_output=False) -> Outcome:
    """Run ``kinrel argv`` in-process (cwd ``workdir``) and classify the outcome (see the module doc)."""
    from kinrel.cli import main

    workdir = Path(workdir)
    before = {p: _digest(p) for p in workdir.rglob("*") if p.is_file()}
    names = _listing(workdir)
    out, err = io.StringIO(), io.StringIO()
    kind, rc, detail = None, None, ""

    def alarm(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    cwd = os.getcwd()
    try:
        os.chdir(workdir)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main([str(a) for a in argv])
    except _Hang:
        kind = "hang"
    except SystemExit as exc:
        rc = exc.code
    except BaseException as exc:  # noqa: BLE001 - the thing being measured
        kind, detail = "traceback", "".join(traceback.format_exception_only(type(exc), exc)).strip()[:300]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        os.chdir(cwd)
    e = err.getvalue()
    changed = [str(p.name) for p, h in before.items() if _digest(p) != h]
    left = sorted(_listing(workdir) - names)
    if kind is None:
        lines = [ln for ln in e.splitlines() if "error:" in ln]
        if "Traceback (most recent call last)" in e:
            kind = "traceback"
        elif rc == 2 and len(lines) == 1 and not changed and not left:
            kind = "clear"
        else:
            kind = "silent"
            detail = f"rc={rc} errors={len(lines)} changed={changed} left={left}"
    return Outcome(kind, rc, out.getvalue(), e, detail, left, changed)


def classify_subprocess(argv, workdir: Path, *, timeout: float = 60.0) -> Outcome:
    """:func:`classify` in a child process (``python -m kinrel.cli``), killed at ``timeout``: the real exit code."""
    import subprocess

    workdir = Path(workdir)
    before = {p: _digest(p) for p in workdir.rglob("*") if p.is_file()}
    names = _listing(workdir)
    env = dict(os.environ, PYTHONPATH=os.environ.get("KINREL_FUZZ_SRC", str(ROOT / "src")))
    try:
        cp = subprocess.run([sys.executable, "-m", "kinrel.cli", *map(str, argv)], cwd=workdir, env=env,
                            capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return Outcome("hang", None, "", str(exc.stderr or ""))
    changed = [str(p.name) for p, h in before.items() if _digest(p) != h]
    left = sorted(_listing(workdir) - names)
    lines = [ln for ln in cp.stderr.splitlines() if "error:" in ln]
    if "Traceback (most recent call last)" in cp.stderr:
        kind = "traceback"
    elif cp.returncode == 2 and len(lines) == 1 and not changed and not left:
        kind = "clear"
    else:
        kind = "silent"
    return Outcome(kind, cp.returncode, cp.stdout, cp.stderr, "" if kind == "clear" else
                   f"rc={cp.returncode} errors={len(lines)} changed={changed} left={left}", left, changed)


#: cases run in a child process: a hang inside compiled code cannot be interrupted in-process
SUBPROCESS = {"assess --samples 1e23", "map 10^10 cells", "forecast --points 10^9", "assess deep inline tables"}


# ---------------------------------------------------------------------------- the case table
def _study(text):
    return {"s.toml": text}


def _edit(base, old, new):
    assert old in base, old
    return base.replace(old, new)


#: issue 16 cases: (id, argv with {placeholders}, extra files {name: text or bytes}).
#: Placeholders: {P} planar study, {M} map study, {T} trajectory study, {LOG}, {CHK}, {MEAS}, {D} work dir,
#: {s} the case's own study s.toml, {c} the case's own c.csv.
CASES = [
    # outputs over inputs / impossible outputs
    ("report -o over its study", ["report", "{P}", "-o", "{P}", "--methods", "analytic", "--cloud-samples", "0"], {}),
    ("best --out over its study", ["best", "{P}", "--out", "{P}"], {}),
    ("map --out over its study", ["map", "{M}", "--out", "{M}"], {}),
    ("map --out over a file the study names", ["map", "{s}", "--out", "{D}/checks.csv"],
     _study(MAP + DEGR.replace("CHECKS", "checks.csv"))),
    ("map --out under /proc", ["map", "{M}", "--out", "/proc/kinrel_x/m.csv"], {}),
    ("map --out /dev/null", ["map", "{M}", "--out", "/dev/null"], {}),
    ("best --out under a regular file", ["best", "{P}", "--out", "{P}/x.csv"], {}),
    ("best --out a directory", ["best", "{P}", "--out", "{D}"], {}),
    ("best --out missing directory", ["best", "{P}", "--out", "{D}/no/such/x.csv"], {}),
    ("trajectory --out missing directory", ["trajectory", "{T}", "--out", "{D}/no/such/t.csv"], {}),
    ("trajectory --out over its study", ["trajectory", "{T}", "--out", "{T}"], {}),
    ("fit-errors -o over measurement",
     ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "-o", "{MEAS}"], {}),
    ("fit-errors -o over study", ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "-o", "{P}"], {}),
    ("report -o missing dir", ["report", "{P}", "-o", "{D}/no/such/r.html", "--methods", "analytic", "--cloud-samples", "0"], {}),
    ("report -o a directory", ["report", "{P}", "-o", "{D}", "--methods", "analytic"], {}),
    ("report -o over failure log",
     ["report", "{P}", "-o", "{LOG}", "--methods", "analytic", "--cloud-samples", "0", "--failure-log", "{LOG}"], {}),
    # silently wrong
    ("units: radius_deg", ["assess", "{s}"], _study(_edit(PLANAR, "radius_mm = 0.7", "radius_deg = 0.7"))),
    ("correlation twice conflicting", ["assess", "{s}"],
     _study(_edit(PLANAR, "[errors.sigma_mm]", "[errors]\ncorrelations = [[\"a_1\",\"a_2\",0.3],[\"a_2\",\"a_1\",-0.5]]\n"
                  "[errors.sigma_mm]"))),
    ("correlation numeric string", ["assess", "{s}"],
     _study(_edit(PLANAR, "[errors.sigma_mm]", "[errors]\ncorrelations = [[\"a_1\",\"a_2\",\"0.3\"]]\n[errors.sigma_mm]"))),
    ("--samples with --ci-half-width", ["assess", "{P}", "--method", "mc", "--samples", "1000", "--ci-half-width", "1e-3"], {}),
    ("trajectory --max-step-deg 0", ["trajectory", "{T}", "--max-step-deg", "0"], {}),
    ("trajectory --max-step-deg -5", ["trajectory", "{T}", "--max-step-deg", "-5"], {}),
    ("map range_mm for joints", ["map", "{s}"], _study(MAP.replace("range_deg", "range_mm"))),
    ("trajectory max_step_mm", ["trajectory", "{s}"], _study(TRAJ.replace("max_step_deg", "max_step_mm"))),
    ("units: height_deg", ["assess", "{s}"], _study(_edit(PLANAR, "radius_mm = 0.7", "radius_mm = 0.7\nheight_deg = 1"))),
    ("units: cone max_tilt_mm", ["assess", "{s}"],
     _study(PLANAR + '\n[tolerance.orientation]\ntype = "cone"\nmax_tilt_mm = 1\n')),
    # found by the generated inputs (tests/test_fuzz_cli.py)
    ("--samples of 400 digits", ["assess", "{P}", "--method", "mc", "--samples", "9" * 400], {}),
    ("--out name too long", ["best", "{P}", "--out", "9" * 400], {}),
    ("a NUL in a file argument", ["report", "{P}", "--accuracy-checks", "\x00", "--methods", "analytic"], {}),
    ("a sigma given as a list", ["assess", "{s}"], _study(_edit(PLANAR, "a_1 = 0.2", "a_1 = [1]"))),
    ("ragged joint list", ["assess", "{s}"], _study(_edit(PLANAR, "joints_deg = [40, 35]", "joints_deg = [[1, 2], [3]]"))),
    ("report with a binary failure log", ["report", "{P}", "--methods", "analytic", "--cloud-samples", "0",
                                          "--failure-log", "{c}", "-o", "{D}/r.html"], {"c.csv": b"\x00\x84\xfe"}),
    ("trajectory --points 10^13", ["trajectory", "{T}", "--points", "9999999999999"], {}),
    ("sensitivity --samples 0", ["sensitivity", "{P}", "--samples", "0"], {}),
    ("sensitivity --seed -1", ["sensitivity", "{P}", "--seed", "-1"], {}),
    ("sensitivity --group malformed", ["sensitivity", "{P}", "--group", "nonsense"], {}),
    ("sensitivity --samples 10^30", ["sensitivity", "{P}", "--samples", str(10**30)], {}),
    ("map chunk_size = 0", ["map", "{s}"], _study(MAP + "chunk_size = 0\n")),
    ("map --chunk-size 0", ["map", "{M}", "--chunk-size", "0"], {}),
    ("compare --rel-tol negative", ["compare", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--rel-tol", "-1"], {}),
    ("compare --rel-tol nan", ["compare", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--rel-tol", "nan"], {}),
    ("fit-errors --bootstrap 0", ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--bootstrap", "0"], {}),
    ("fit-errors --bootstrap -3", ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--bootstrap", "-3"], {}),
    ("simultaneous failures same hour", ["nhpp", "{c}"],
     {"c.csv": "hours,type\n100,failure\n100,failure\n250,failure\n400,failure\n600,failure\n800,end\n"}),
    ("measurement of 1e308 mm", ["compare", "{P}", "{c}", "--target", "A", "--noise-mm", "0.01"],
     {"c.csv": "x,y,z\n" + "1e308,1e308,1e308\n" * 6}),
    ("iso9283 measurement of 1e308 mm", ["iso9283", "{c}"],
     {"c.csv": "pose_id,x,y,z\n" + "P1,1e308,1e308,1e308\nP1,-1e308,1e308,1e308\n" * 3}),
    # tracebacks
    ("nhpp --seed -1", ["nhpp", "{LOG}", "--seed", "-1"], {}),
    ("compare --seed -1", ["compare", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "--seed", "-1"], {}),
    ("assess --seed -1", ["assess", "{P}", "--method", "mc", "--seed", "-1"], {}),
    ("binary --csv for fk", ["fk", "planar_2r", "--csv", "{c}"], {"c.csv": b"\x00\xff\xfe\x01binary\x80"}),
    ("binary --csv for ik", ["ik", "planar_2r", "--csv", "{c}"], {"c.csv": b"\x00\xff\xfe\x01binary\x80"}),
    ("binary failure log", ["weibull", "{c}"], {"c.csv": b"\x00\xff\xfe\x01binary\x80"}),
    ("binary measurement", ["compare", "{P}", "{c}", "--target", "A"], {"c.csv": b"\x00\xff\xfe\x01binary\x80"}),
    ("csv field longer than the csv limit (fk)", ["fk", "planar_2r", "--csv", "{c}"], {"c.csv": "1," + "2" * 200_000 + "\n"}),
    ("csv field longer than the csv limit (nhpp)", ["nhpp", "{c}"], {"c.csv": "hours,type\n" + "x" * 200_000 + ",failure\n"}),
    ("csv field longer than the limit (compare)", ["compare", "{P}", "{c}", "--target", "A"],
     {"c.csv": "x,y,z\n" + "1" * 200_000 + ",1,1\n"}),
    ("resume without a run", ["map", "{M}", "--resume"], {}),
    # messages that mislead
    ("per_move a string", ["assess", "{s}"], _study(_edit(PLANAR, "[errors.sigma_mm]", "[errors]\nper_move = \"theta_1\"\n"
                                                                                       "[errors.sigma_mm]"))),
    ("per_move_groups a string", ["assess", "{s}"],
     _study(_edit(PLANAR, "[errors.sigma_mm]", "[errors]\nper_move_groups = \"encoder\"\n[errors.sigma_mm]"))),
    ("trajectory targets a string", ["trajectory", "{s}"],
     _study(TRAJ.split("[[trajectory.waypoints]]")[0] + "targets = \"compact\"\n")),
    ("accuracy_checks = /etc/passwd", ["forecast", "{s}"],
     _study(PLANAR + DEGR.replace("CHECKS", "/etc/passwd"))),
    ("a 200,000-character field echoed", ["assess", "{s}"],
     _study(_edit(_edit(PLANAR, 'name = "A"', 'name = "' + "A" * 200_000 + '"'),
                  "joints_deg = [40, 35]", 'joints_deg = "' + "x" * 200_000 + '"'))),
    ("assess --samples 0", ["assess", "{P}", "--method", "mc", "--samples", "0"], {}),
    ("assess --samples 1e23", ["assess", "{P}", "--method", "mc", "--samples", str(10**23)], {}),
    ("map 10^10 cells", ["map", "{M}", "--size", "100000", "100000"], {}),
    ("ik with a bad tool study", ["ik", "{s}", "0.4", "0.3", "0"], _study(_edit(PLANAR, "[errors.sigma_mm]",
                                                                                 "[tool]\nposition_mm = \"x\"\n[errors.sigma_mm]"))),
    ("rotation not orthonormal", ["assess", "{s}"], _study(_edit(PLANAR, 'type = "cylinder"\nradius_mm = 0.7',
                                                                 'type = "box"\nhalf_widths_mm = [1, 1, 1]\n'
                                                                 'rotation = [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]'))),
    ("rotation of a wrong shape", ["assess", "{s}"], _study(_edit(PLANAR, 'type = "cylinder"\nradius_mm = 0.7',
                                                                  'type = "box"\nhalf_widths_mm = [1, 1, 1]\n'
                                                                  'rotation = [1, 2]'))),
    ("bad joint_convention", ["assess", "{s}"], _study(_edit(PLANAR, 'name = "planar_2r"',
                                                             'name = "planar_2r"\njoint_convention = "nonsense"'))),
    ("forecast --points 10^9", ["forecast", "{s}", "--points", "1000000000"],
     _study(PLANAR + DEGR.replace("CHECKS", str(EXAMPLES / "accuracy_checks_synthetic.csv")))),
    ("weibull --confidence 2", ["weibull", "{LOG}", "--confidence", "2"], {}),
    ("nhpp --alpha nan", ["nhpp", "{LOG}", "--alpha", "nan"], {}),
    ("nhpp --at -5", ["nhpp", "{LOG}", "--at", "-5"], {}),
    ("nhpp --end-time inf", ["nhpp", "{LOG}", "--end-time", "inf"], {}),
    ("calibrate --write-urdf over data", ["calibrate", "planar_2r", "{c}", "--write-urdf", "{c}"],
     {"c.csv": "j1,j2,x,y\n0.1,0.2,0.5,0.1\n"}),
    ("fk nan joint", ["fk", "planar_2r", "nan", "0"], {}),
    ("fk inf joint", ["fk", "planar_2r", "inf", "0"], {}),
    ("ik nan", ["ik", "fanuc_lrmate200id7l", "nan", "0", "500", "180", "0", "0"], {}),
    ("robots unknown", ["robots", "no_such_robot"], {}),
    ("iso9283 empty", ["iso9283", "{c}"], {"c.csv": ""}),
    ("weibull one row", ["weibull", "{c}"], {"c.csv": "hours,type\n5,failure\n"}),
    ("forecast without degradation", ["forecast", "{P}"], {}),
    ("report --dpi 0", ["report", "{P}", "--dpi", "0"], {}),
    ("report --samples -1", ["report", "{P}", "--samples", "-1"], {}),
    ("map --r-min 2", ["map", "{M}", "--r-min", "2"], {}),
    ("map size 0", ["map", "{M}", "--size", "0", "3"], {}),
    ("trajectory --points 0", ["trajectory", "{T}", "--points", "0"], {}),
    ("trajectory --draws 1", ["trajectory", "{T}", "--draws", "1"], {}),
    ("best --ci-half-width 0", ["best", "{P}", "--ci-half-width", "0"], {}),
    ("best --min-sigma -1", ["best", "{P}", "--min-sigma", "-1"], {}),
    ("assess --rel-ci 0", ["assess", "{P}", "--method", "mc", "--rel-ci", "0"], {}),
    ("assess --ci-half-width nan", ["assess", "{P}", "--method", "mc", "--ci-half-width", "nan"], {}),
    ("assess unknown target", ["assess", "{P}", "--target", "nope"], {}),
    ("assess missing study", ["assess", "{D}/none.toml"], {}),
    ("assess binary study", ["assess", "{s}"], {"s.toml": b"\x00\xff\xfe\x01binary\x80"}),
    ("assess deep inline tables", ["assess", "{s}"], {"s.toml": "a = " + "[" * 5000 + "]" * 5000 + "\n"}),
]


def materialise(workdir: Path, argv, files):
    """Write the shared inputs and the case's files into ``workdir``; the argv with its placeholders filled."""
    workdir = Path(workdir)
    base = {"P": ("p.toml", PLANAR), "M": ("m.toml", MAP), "T": ("t.toml", TRAJ), "LOG": ("log.csv", LOG),
            "CHK": ("checks.csv", CHECKS), "MEAS": ("meas.csv", MEAS)}
    names = {}
    for key, (name, text) in base.items():
        (workdir / name).write_text(text, encoding="utf-8")
        names[key] = str(workdir / name)
    for name, content in files.items():
        p = workdir / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    names.update({"D": str(workdir), "s": str(workdir / "s.toml"), "c": str(workdir / "c.csv")})
    return [a.format(**names) if "{" in a else a for a in argv]


def run_table(timeout: float = 60.0):
    import tempfile

    counts: dict = {}
    rows = []
    for cid, argv, files in CASES:
        with tempfile.TemporaryDirectory() as d:
            args = materialise(Path(d), argv, files)
            o = (classify_subprocess if cid in SUBPROCESS else classify)(args, Path(d), timeout=timeout)
        counts[o.kind] = counts.get(o.kind, 0) + 1
        rows.append((cid, o.kind, (o.detail or o.err.strip().splitlines()[-1:] and o.err.strip().splitlines()[-1])[:160]))
    return counts, rows


if __name__ == "__main__":
    sys.setrecursionlimit(10_000)
    counts, rows = run_table(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)
    for cid, kind, msg in rows:
        print(f"{kind:<10} {cid:<45} {msg}")
    print(counts, "of", len(rows))
