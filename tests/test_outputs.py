"""What kinrel writes (issue 16): CSVs pandas reads, outputs never over inputs, resume that
checks each chunk's identity and shape, TLS settings, and the library's input checks."""
from __future__ import annotations

import io
import json
import math
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fuzz_support as fz
from kinrel import KinrelError
from kinrel.cli import main


def run(argv, cwd=None):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture
def work(tmp_path):
    fz.materialise(tmp_path, [], {})
    return tmp_path


# ------------------------------------------------------------------------- every CSV kinrel writes
def _read(path):
    first = Path(path).read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# kinrel "), first  # a real comment line, not a quoted CSV field
    json.loads(first.split(": ", 1)[1], parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    return pd.read_csv(path, comment="#")


def test_map_csv_and_npz(work):
    from kinrel.workspace import ReliabilityMap

    rc, _, err = run(["map", work / "m.toml", "--out", work / "res"])
    assert rc == 0, err
    df = _read(work / "res" / "map.csv")
    m = ReliabilityMap.from_npz(work / "res" / "map.npz")
    assert list(df.columns) == m.csv_columns()
    assert len(df) == 9 and df["reliability"].between(0, 1).all()
    np.testing.assert_allclose(df["reliability"].to_numpy(), m.reliability.ravel())
    assert not list((work / "res").glob(".*.part"))


def test_trajectory_csv(work):
    rc, _, err = run(["trajectory", work / "t.toml", "--points", "4", "--no-operation", "--out", work / "t.csv"])
    assert rc == 0, err
    df = _read(work / "t.csv")
    assert len(df) == 4
    n = 6
    assert list(df.columns) == (["k", "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad", "branch"]
                                + [f"q{j + 1}_rad" for j in range(n)]
                                + ["reliability", "half_width", "samples", "analytic", "position_reliability",
                                   "orientation_reliability", "limiting", "condition_number", "below_r_min"])


def test_best_csv(work):
    from kinrel.cli.best import COLUMNS

    rc, _, err = run(["best", work / "p.toml", "--out", work / "b.csv"])
    assert rc == 0, err
    df = pd.read_csv(work / "b.csv", comment="#")
    assert list(df.columns) == COLUMNS
    assert set(df["target"]) == {"A", "B", "C"}


@pytest.mark.parametrize("argv", [
    ["report", "{P}", "-o", "{P}", "--methods", "analytic", "--cloud-samples", "0"],
    ["best", "{P}", "--out", "{P}"],
    ["map", "{M}", "--out", "{M}"],
    ["trajectory", "{T}", "--out", "{T}"],
    ["fit-errors", "{P}", "{MEAS}", "--target", "A", "--noise-mm", "0.01", "-o", "{MEAS}"],
    ["report", "{P}", "-o", "{LOG}", "--methods", "analytic", "--failure-log", "{LOG}"],
])
def test_outputs_never_replace_inputs(work, argv):
    args = fz.materialise(work, argv, {})
    before = {p: p.read_bytes() for p in work.iterdir() if p.is_file()}
    rc, _, err = run(args)
    assert rc == 2 and "is an input" in err or "not a directory" in err, err
    assert {p: p.read_bytes() for p in work.iterdir() if p.is_file()} == before


def test_report_replaces_an_old_report_whole(work):
    out = work / "r.html"
    out.write_text("old report")
    rc, _, err = run(["report", work / "p.toml", "-o", out, "--methods", "analytic", "--cloud-samples", "0"])
    assert rc == 0, err
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>") or text.lstrip().lower().startswith("<!doctype html"), text[:50]
    assert text.rstrip().endswith("</html>")
    assert not list(work.glob(".r.html.*"))


# ------------------------------------------------------------------------- resume
def _map(work, out, *extra):
    rc, _, err = run(["map", work / "m.toml", "--chunk-size", "3", "--out", out, *extra])
    assert rc == 0, err
    return pd.read_csv(out / "map.csv", comment="#"), err


def test_manifest_and_chunks_carry_the_run_identity(work):
    from kinrel import __version__

    _map(work, work / "a")
    man = json.loads((work / "a" / "chunks" / "manifest.json").read_text())
    assert man["kinrel_version"] == __version__ and len(man["spec_hash"]) == 64
    with np.load(work / "a" / "chunks" / "chunk_000001.npz") as z:
        assert json.loads(str(z["__meta__"]))["spec_hash"] == man["spec_hash"]


def test_resume_recomputes_truncated_foreign_and_wrong_shaped_chunks(work, tmp_path_factory):
    ref, _ = _map(work, work / "a")
    # another run (a different grid) whose chunk 1 is copied in: another identity
    other = work / "m2.toml"
    other.write_text(fz.MAP.replace("[[0, 60], [20, 60]]", "[[0, 50], [20, 60]]"))
    rc, _, err = run(["map", other, "--chunk-size", "3", "--out", work / "b"])
    assert rc == 0, err
    chunks = work / "a" / "chunks"
    (chunks / "chunk_000001.npz").write_bytes((work / "b" / "chunks" / "chunk_000001.npz").read_bytes())
    # chunk 0 truncated (a kill mid-copy, a full disk)
    c0 = chunks / "chunk_000000.npz"
    c0.write_bytes(c0.read_bytes()[: c0.stat().st_size // 2])
    # chunk 2 with this run's identity but one item instead of three
    with np.load(chunks / "chunk_000002.npz") as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(chunks / "chunk_000002.npz", **{k: (v if k == "__meta__" else v[:1]) for k, v in arrays.items()})
    again, err = _map(work, work / "a", "--resume")
    for name, why in (("chunk_000000", "unreadable"), ("chunk_000001", "another run"), ("chunk_000002", "wrong shape")):
        assert name in err and why in err, err
    pd.testing.assert_frame_equal(again, ref)


def test_resume_keeps_good_chunks(work):
    ref, _ = _map(work, work / "a")
    again, err = _map(work, work / "a", "--resume")
    assert "computed again" not in err
    pd.testing.assert_frame_equal(again, ref)


# ------------------------------------------------------------------------- TLS for a scheduler
def test_tls_settings_are_checked(tmp_path):
    from kinrel.workspace import Execution

    ca, cert = tmp_path / "ca.pem", tmp_path / "c.pem"
    ca.write_text("x")
    cert.write_text("x")
    with pytest.raises(KinrelError, match="tls:// scheduler needs"):
        Execution(scheduler="tls://10.0.0.1:8786")
    with pytest.raises(KinrelError, match="only for a tls://"):
        Execution(scheduler="tcp://10.0.0.1:8786", tls={"ca_file": ca, "cert": cert})
    with pytest.raises(KinrelError, match="existing PEM"):
        Execution(scheduler="tls://h:1", tls={"ca_file": tmp_path / "none.pem", "cert": cert})
    with pytest.raises(KinrelError, match="unknown key"):
        Execution(scheduler="tls://h:1", tls={"ca_file": ca, "cert": cert, "password": "x"})
    e = Execution(scheduler="tls://h:1", tls={"ca_file": ca, "cert": cert})
    assert e.tls == {"ca_file": str(ca), "cert": str(cert)}


def test_tls_becomes_a_dask_security(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    import dask.distributed

    from kinrel.workspace import Execution
    from kinrel.workspace.execution import open_client

    ca, cert, key = (tmp_path / n for n in ("ca.pem", "c.pem", "k.pem"))
    for f in (ca, cert, key):
        f.write_text("x")
    seen = {}

    def fake_client(addr, timeout=None, security=None):
        seen.update(addr=addr, security=security)
        raise OSError("no cluster here")

    monkeypatch.setattr(dask.distributed, "Client", fake_client)
    with pytest.raises(KinrelError, match="cannot connect"):
        open_client(Execution(scheduler="tls://h:1", tls={"ca_file": ca, "cert": cert, "key": key}))
    sec = seen["security"]
    assert seen["addr"] == "tls://h:1" and sec.require_encryption
    assert (sec.tls_ca_file, sec.tls_client_cert, sec.tls_client_key) == (str(ca), str(cert), str(key))


def test_cli_tls_flags(work):
    rc, _, err = run(["map", work / "m.toml", "--scheduler", "tls://127.0.0.1:1"])
    assert rc == 2 and "--tls-ca-file" in err


# ------------------------------------------------------------------------- library input checks
def test_library_inputs_raise_kinrel_error():
    from kinrel import get_robot
    from kinrel.geometry.kinematics import condition_number, fk
    from kinrel.geometry.rotations import make_transform

    m = get_robot("planar_2r")
    with pytest.raises(KinrelError, match="model: expected a RobotModel"):
        fk(None, [0, 0])
    with pytest.raises(KinrelError, match="length"):
        condition_number(m, [0.1, 0.2], length=0)
    with pytest.raises(KinrelError, match="p: "):
        make_transform(np.eye(3), [1, 2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(KinrelError, match="complex"):
            fk(m, np.array([0.1 + 1j, 0.2]))
    T = make_transform(np.eye(3), [[1, 2, 3], [4, 5, 6]])
    assert T.shape == (2, 4, 4) and T[1, 2, 3] == 6


# ------------------------------------------------------------------------- rotations in study files
def _box_study(**rot):
    return {"study": {"name": "t"}, "robot": "planar_2r", "errors": {"sigma_mm": {"a_1": 0.1}},
            "targets": [{"name": "A", "joints_deg": [40, 35]}],
            "tolerance": {"position": {"type": "box", "half_widths_mm": [1, 2, 3], **rot}}}


def test_box_rotation_as_angles_and_vector():
    from kinrel.study import parse_study

    c30, s30 = math.cos(math.radians(30)), math.sin(math.radians(30))
    rz30 = np.array([[c30, -s30, 0], [s30, c30, 0], [0, 0, 1]])  # written out: a turn of 30 deg about z
    for rot in ({"rotation_wpr_deg": [0, 0, 30]}, {"rotation_zyx_deg": [30, 0, 0]},
                {"rotation_vector_deg": [0, 0, 30]}, {"rotation": np.round(rz30, 7).tolist()}):
        R = np.array(parse_study(_box_study(**rot)).tolerance.to_dict()["rotation"])
        np.testing.assert_allclose(R, rz30, atol=1e-7)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    # W, P, R compose as Rz(R) Ry(P) Rx(W): compare to the product written out
    w, p = math.radians(10), math.radians(20)
    rx = np.array([[1, 0, 0], [0, math.cos(w), -math.sin(w)], [0, math.sin(w), math.cos(w)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    R = np.array(parse_study(_box_study(rotation_wpr_deg=[10, 20, 30])).tolerance.to_dict()["rotation"])
    np.testing.assert_allclose(R, rz30 @ ry @ rx, atol=1e-12)


@pytest.mark.parametrize("rot,word", [({"rotation": [[1, 0.01, 0], [0, 1, 0], [0, 0, 1]]}, "orthonormal"),
                                      ({"rotation": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "det"),
                                      ({"rotation_wpr_mm": [1, 2, 3]}, "angle"),
                                      ({"rotation_wpr_deg": [1, 2]}, "3 values"),
                                      ({"rotation_wpr_deg": [1, 2, 3], "rotation_vector_deg": [0, 0, 1]}, "once")])
def test_bad_rotations(rot, word):
    from kinrel.study import parse_study

    with pytest.raises(KinrelError, match=word):
        parse_study(_box_study(**rot))


# ------------------------------------------------------------------------- IK in assess and ik
CART = """
[study]
name = "cart"
[robot]
name = "fanuc_lrmate200id7l"
[tool]
position_mm = [0, 0, 100]
[errors.groups]
manufacturing_mm = 0.02
encoder_deg = 0.01
[[targets]]
name = "p"
position_mm = [600, 100, 300]
wpr_deg = [180, 0, 0]
branch = "front/up/noflip"
[tolerance.position]
type = "sphere"
radius_mm = 1
"""


def test_assess_json_says_which_joint_angles_ik_chose(tmp_path):
    from kinrel.geometry.kinematics import fk
    from kinrel.study import load_study

    s = tmp_path / "c.toml"
    s.write_text(CART)
    rc, out, err = run(["assess", s, "--json"])
    assert rc == 0, err
    conf = json.loads(out)["study"]["configurations"]["p"]
    assert conf["source"] == "pose" and conf["branch"] == "front/up/noflip"
    T = fk(load_study(s).model, conf["q"])  # the chosen angles reach the requested pose, tool included
    np.testing.assert_allclose(T[:3, 3], [0.6, 0.1, 0.3], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-9)


def test_ik_uses_the_study_tool(tmp_path):
    from kinrel import get_robot
    from kinrel.geometry.kinematics import fk
    from kinrel.study import load_study

    s = tmp_path / "c.toml"
    s.write_text(CART)
    rc, out, err = run(["ik", s, "600", "100", "300", "180", "0", "0", "--mm", "--deg", "--json"])
    assert rc == 0, err
    sols = np.array(json.loads(out)["solutions"])
    model = load_study(s).model
    for q in sols:
        np.testing.assert_allclose(fk(model, q)[:3, 3], [0.6, 0.1, 0.3], atol=1e-9)
    # the bare arm's faceplate is 100 mm above the tool point: the tool was used
    np.testing.assert_allclose(fk(get_robot("fanuc_lrmate200id7l"), sols[0])[:3, 3], [0.6, 0.1, 0.4], atol=1e-9)


# ------------------------------------------------------------------------- lifetime
def test_nhpp_cvm_on_a_long_log_is_bounded():
    from kinrel.lifetime import nhpp

    t = np.sort(np.random.default_rng(5).uniform(0, 1e6, 200_000))
    r = nhpp.cramer_von_mises(t, 1e6, n_sim=4000, seed=1)
    assert r.n_sim * r.m <= nhpp._CVM_DRAWS and r.n_sim >= 200 and 0 < r.p_value <= 1


def test_nhpp_cvm_blocks_equal_one_draw(monkeypatch):
    """The blocked simulation consumes the same stream: p equals the direct computation (written out here)."""
    from kinrel.lifetime import nhpp

    t = np.sort(np.random.default_rng(2).uniform(0, 100.0, 40))
    monkeypatch.setattr(nhpp, "_CVM_BLOCK", 7 * 40)  # blocks of 7 simulated logs
    r = nhpp.cramer_von_mises(t, 100.0, n_sim=300, seed=3)
    z = t / 100.0
    m = z.size
    i = np.arange(1, m + 1)

    def c2(zz):
        b = (m - 1) / (-np.log(zz)).sum(-1)
        return 1 / (12 * m) + ((zz ** b[..., None] - (2 * i - 1) / (2 * m)) ** 2).sum(-1)

    null = c2(np.sort(np.random.default_rng(3).random((300, m)), axis=1))
    assert r.p_value == (1 + np.count_nonzero(null >= c2(z))) / 301


def test_repairable_log_with_simultaneous_failures_is_refused(tmp_path):
    from kinrel.lifetime import read_failure_log

    p = tmp_path / "log.csv"
    p.write_text("hours,type\n100,failure\n100,failure\n250,failure\n800,end\n")
    with pytest.raises(KinrelError, match="same time 100 h"):
        read_failure_log(p)
    p.write_text("hours,type\n100,failure\n100,failure\n250,failure\n")
    assert read_failure_log(p, kind="lives").n_failures == 3  # ages of different units may be equal


# ------------------------------------------------------------------------- what users see of warnings
def test_warnings_users_see(monkeypatch, capsys):
    import kinrel.cli as cli

    class W:
        def __init__(self, category, message, filename):
            self.category, self.message, self.filename = category, message, filename

    assert cli._warning_line(W(ResourceWarning, "unclosed file <_io.TextIOWrapper>", "x.py")) is None
    line = cli._warning_line(W(RuntimeWarning, "overflow encountered in multiply", "/site-packages/numpy/core/x.py"))
    assert "numerical trouble" in line and "overflow" in line
    assert len(cli._bounded("field " + "x" * 200_000)) < 300
