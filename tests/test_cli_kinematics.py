import json

import numpy as np
import pytest

from kinrel.cli import main
from kinrel.geometry.inverse import pose_error
from kinrel.geometry.kinematics import fk
from kinrel.geometry.robots import get_robot
from kinrel.geometry.rotations import make_transform, wpr_to_matrix


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_robots_json(capsys):
    code, out, _ = run(capsys, "robots", "--json")
    assert code == 0
    names = {r["name"] for r in json.loads(out)}
    assert {"fanuc_lrmate200id7l", "fanuc_lrmate200id", "paper_table2", "planar_2r", "puma560", "ur5e"} <= names


def test_fk_json_zero_pose(capsys):
    code, out, _ = run(capsys, "fk", "fanuc_lrmate200id7l", *["0"] * 6, "--json")
    rec = json.loads(out)
    assert code == 0 and set(rec) >= {"robot", "position", "rotation", "wpr"}
    np.testing.assert_allclose(rec["position"], [0.550, 0, 0.475], atol=1e-12)
    np.testing.assert_allclose(np.array(rec["rotation"])[:, 2], [1, 0, 0], atol=1e-12)


def test_fk_ik_csv_round_trip(capsys, tmp_path):
    m = get_robot("fanuc_lrmate200id7l")
    q = np.array([[10, 20, -10, 30, -40, 50], [-30, 5, 15, -20, -70, 10]], float)
    f = tmp_path / "q.csv"
    f.write_text("j1,j2,j3,j4,j5,j6\n" + "\n".join(",".join(map(str, r)) for r in q))
    code, out, _ = run(capsys, "fk", "fanuc_lrmate200id7l", "--csv", str(f), "--deg", "--json")
    recs = json.loads(out)
    assert code == 0 and len(recs) == 2
    poses = tmp_path / "p.csv"
    poses.write_text("\n".join(",".join(map(str, r["position"] + r["wpr"])) for r in recs))
    code, out, _ = run(capsys, "ik", "fanuc_lrmate200id7l", "--csv", str(poses), "--json")
    sols = json.loads(out)
    assert code == 0
    for qi, rec, s in zip(np.radians(q), recs, sols):
        Q = np.array(s["solutions"])
        assert np.abs(Q - qi).max(axis=1).min() < 1e-8
        T = make_transform(wpr_to_matrix(rec["wpr"]), rec["position"])
        assert pose_error(T, fk(m, Q)).max() < 1e-9


@pytest.mark.parametrize("argv,msg", [
    (["fk", "nope", "0"], "robot: expected one of"),
    (["fk", "planar_2r", "0"], "expects 2 joint angles"),
    (["fk", "planar_2r", "0", "nan"], "finite"),
    (["fk", "fanuc_lrmate200id7l", "0", "0", "0", "0", "130", "0", "--deg"], "outside its limits"),
    (["ik", "fanuc_lrmate200id7l", "2", "0", "0", "0", "0", "0"], "out of reach"),
    (["ik", "fanuc_lrmate200id7l", "1", "2"], "expected 6 values"),
    (["fk", "planar_2r", "--csv", "/nonexistent.csv"], "cannot read"),
])
def test_cli_errors_exit_2_with_one_line(capsys, argv, msg):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert msg in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_usage_error_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["fk", "planar_2r", "1", "x"])
    assert e.value.code == 2


def test_out_of_limits_warning_flag(capsys):
    code, out, err = run(capsys, "fk", "fanuc_lrmate200id7l", "0", "0", "0", "0", "130", "0", "--deg",
                         "--allow-out-of-limits")
    assert code == 0 and "warning" in err and "outside its limits" in err


# ---------------------------------------------------------------- few poses: the kernels as Python
def _cli_process(*argv, compiled=False):
    """``python -m kinrel.cli ARGV`` in a child process: (exit code, stdout, whether Numba was imported).

    ``compiled``: with NUMBA_DISABLE_JIT=0, which the CLI keeps (the kernels compiled, from the cache)."""
    import os
    import pathlib
    import subprocess
    import sys

    src = str(pathlib.Path(__file__).resolve().parents[1] / "src")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env["PYTHONPATH"] = src
    if compiled:
        env["NUMBA_DISABLE_JIT"] = "0"
    code = ("import sys\nfrom kinrel.cli import main\nsys.argv = ['kinrel', *sys.argv[1:]]\nrc = main()\n"
            "sys.stderr.write('numba imported: %s\\n' % ('numba' in sys.modules))\nsys.exit(rc)")
    cp = subprocess.run([sys.executable, "-c", code, *map(str, argv)], env=env, capture_output=True, text=True, timeout=300)
    assert "numba imported: " in cp.stderr, cp.stderr
    return cp.returncode, cp.stdout, "numba imported: True" in cp.stderr


@pytest.mark.parametrize("name", ["fanuc_lrmate200id7l", "ur5e", "franka_panda", "planar_2r"])
def test_fk_of_one_configuration_runs_the_kernels_as_python_with_the_compiled_bits(name):
    """kinrel fk of one configuration does not import Numba (its kernels run as Python, ~1 ms, where
    Numba's first use costs 0.3-0.4 s) and prints the compiled library's pose bit for bit."""
    m = get_robot(name)
    rng = np.random.default_rng(5)
    lo, hi = m.limits[:, 0], m.limits[:, 1]
    qm = lo + (hi - lo) * rng.uniform(0.1, 0.9, m.n)
    q = m.from_mechanical(qm)
    code, out, numba_imported = _cli_process("fk", name, *[repr(float(v)) for v in q], "--json")
    assert code == 0 and not numba_imported
    rec = json.loads(out)
    T = fk(m, q[None])[0]  # compiled, in this process
    np.testing.assert_array_equal(rec["position"], T[:3, 3])
    np.testing.assert_array_equal(rec["rotation"], T[:3, :3])


def test_ik_of_one_pose_prints_the_same_interpreted_and_compiled():
    """kinrel ik of one pose, closed form (FANUC) and numerical (xArm 7, random starts): the same
    output byte for byte with the kernels as Python and compiled; a --csv batch is compiled."""
    for argv in (("ik", "fanuc_lrmate200id7l", "0.6", "0.1", "0.3", "180", "0", "0", "--deg", "--json"),
                 ("ik", "xarm7", "0.4", "0.1", "0.3", "180", "0", "0", "--deg", "--json")):
        c1, out1, imported1 = _cli_process(*argv)
        c2, out2, imported2 = _cli_process(*argv, compiled=True)
        assert c1 == c2 == 0 and not imported1 and imported2
        assert out1 == out2 and json.loads(out1)["solutions"]


def test_a_batch_or_many_starts_compiles(tmp_path):
    from kinrel.cli import _few_poses, build_parser

    f = tmp_path / "q.csv"
    f.write_text("0,0,0,0,0,0\n")
    p = build_parser()
    assert _few_poses(p.parse_args(["fk", "ur5e", "0", "0", "0", "0", "0", "0"]))
    assert not _few_poses(p.parse_args(["fk", "ur5e", "--csv", str(f)]))
    assert _few_poses(p.parse_args(["ik", "xarm7", "0.4", "0.1", "0.3", "180", "0", "0", "--deg"]))
    assert not _few_poses(p.parse_args(["ik", "xarm7", "0.4", "0.1", "0.3", "180", "0", "0", "--deg", "--starts", "1000"]))
    assert not _few_poses(p.parse_args(["robots"]))
    code, out, numba_imported = _cli_process("fk", "ur5e", "--csv", str(f), "--json")
    assert code == 0 and numba_imported and len(json.loads(out)) == 1
