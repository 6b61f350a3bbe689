"""HTML report: content, escaping, warnings, the CLI, and an end-to-end render in headless Chromium.

The Chromium test needs ``/usr/bin/chromium`` (``.ci/install-chromium.sh``); it is skipped
with a reason when Chromium is missing outside CI and fails in CI (``CI=true``).
"""
from __future__ import annotations

import argparse
import base64
import io
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.image  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from kinrel import KinrelError  # noqa: E402
from kinrel import report as rep  # noqa: E402
from kinrel.reliability import ReliabilityResult  # noqa: E402
from kinrel.study.files import load_study, parse_study  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PLANAR = EXAMPLES / "planar_2r_table9.toml"
DEMO = EXAMPLES / "fanuc_lrmate200id7l_insertion.toml"
FIG_RE = re.compile(r'<figure><img src="data:image/png;base64,[A-Za-z0-9+/=]+" alt="([^"]*)"><figcaption>([^<]*)'
                    r"</figcaption></figure>")
CHROMIUM = "/usr/bin/chromium"
IMG_RE = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


def _methods():
    avail = rep.available_methods()
    return [m for m in ("analytic", "mc") if m in avail]


@pytest.fixture(scope="module")
def planar_report(tmp_path_factory):
    """One small report of the planar 2R study (analytic + mc where installed), written once."""
    out = tmp_path_factory.mktemp("report") / "planar.html"
    summary = rep.write_report(load_study(PLANAR), out, methods=_methods() or None, samples=20000, seed=3,
                               cloud_samples=800, dpi=70)
    return out, summary


# ----------------------------------------------------------------------------- content
def test_report_is_self_contained_and_figures_decode(planar_report):
    path, summary = planar_report
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    # no external resources, no scripts
    assert "<script" not in text.lower() and "<link" not in text.lower()
    assert not re.search(r'(src|href)="(?!data:|#)', text)
    assert "http://" not in text and "https://" not in text and "@import" not in text
    imgs = IMG_RE.findall(text)
    n_results = len(summary["results"])
    # method comparison + pose cloud + importance, + convergence when a sampling method ran
    assert len(imgs) == 3 + int(any(r["method"] == "mc" for r in summary["results"]))
    for b64 in imgs:
        png = base64.b64decode(b64)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        img = matplotlib.image.imread(io.BytesIO(png))
        assert img.shape[0] > 50 and img.shape[1] > 50 and float(img.std()) > 0.01
    assert text.count("<figcaption>") == len(imgs)
    # inputs with units, results per target
    for needle in ("planar_2r_table9", "table9", "theta_1", "a_1", "cylinder", "radius", "0.7", "mm", "deg",
                   "95 % CI", "Method notes"):
        assert needle in text
    assert n_results >= 1
    for r in summary["results"]:
        assert f"{r['reliability']:.6f}" in text
    # the time columns: the estimates' work and their one-time set-up apart (results and method notes)
    assert "<th>time (ms)</th><th>set-up (ms)</th>" in text and "<th>work (s)</th><th>set-up (s)</th>" in text
    for r in summary["results"]:
        assert r["setup_s"] is not None and f"{r['setup_s'] * 1e3:.1f}" in text


def test_summary_json_is_the_results(planar_report):
    path, summary = planar_report
    assert summary["report"] == str(path)
    json.dumps(summary)
    res = {r["method"]: r for r in summary["results"]}
    if "analytic" in res:
        # Table 9 with sigma(theta_1) in arcminutes: exact first-order R = 0.9372 (REFERENCE.md)
        assert res["analytic"]["reliability"] == pytest.approx(0.9372, abs=5e-4)
    if "mc" in res:
        lo, hi = res["mc"]["ci"]
        assert lo < res["mc"]["reliability"] < hi
        assert res["mc"]["samples"] == 20000


def test_text_is_escaped(tmp_path):
    raw = {
        "study": {"name": "<b>x</b>", "description": "<script>alert('x')</script> & more"},
        "robot": "planar_2r",
        "errors": {"sigma_mm": {"a_1": 0.2, "a_2": 0.2}},
        "targets": [{"name": "t<1>", "joints_deg": [40, 35]}],
        "tolerance": {"position": {"type": "cylinder", "radius_mm": 0.7}},
    }
    study = parse_study(raw)
    html_text = rep.build_report(study, methods=["analytic"], cloud_samples=0, dpi=40)
    assert "<script>" not in html_text and "<b>x</b>" not in html_text
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt; &amp; more" in html_text
    assert "t&lt;1&gt;" in html_text


def test_unknown_method_is_a_warning_not_an_error():
    study = load_study(PLANAR)
    run = rep.run_study(study, methods=["analytic", "no_such_method"], cloud_samples=0)
    assert any("no_such_method" in w and "not available" in w for w in run.warnings)
    assert {r.method for r in run.results} <= {"analytic"}
    html_text = rep.render_html(run, dpi=40)
    assert "no_such_method" in html_text


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    """The demo study's report with its life data (the inputs of ``make demo``), smaller runs and grids."""
    out = tmp_path_factory.mktemp("demo") / "demo.html"
    summary = rep.write_report(load_study(DEMO), out, methods=_methods() or None, samples=20000, seed=3,
                               cloud_samples=600, map_size=24, dpi=60,
                               failure_log=EXAMPLES / "failure_log_synthetic.csv")
    return out.read_text(encoding="utf-8"), summary


def _section(text: str, sid: str) -> str:
    m = re.search(rf'<section id="{sid}">(.*?)</section>', text, re.S)
    assert m, f"no section {sid}"
    return m.group(1)


def test_every_figure_is_numbered_and_captioned(demo_report, planar_report):
    import html as _html

    for text in (demo_report[0], planar_report[0].read_text(encoding="utf-8")):
        figs = FIG_RE.findall(text)
        assert len(figs) == len(IMG_RE.findall(text)) == text.count("<figure>") > 0
        for k, (alt, cap) in enumerate(figs, start=1):
            cap = _html.unescape(cap)
            assert cap.startswith(f"Figure {k}. ") and len(cap) > len(f"Figure {k}. ") + 30
            assert _html.unescape(alt) == cap


def test_demo_report_has_the_joint_map_and_the_workspace_map(demo_report):
    import html as _html

    text, _ = demo_report
    sec = _html.unescape(_section(text, "map"))
    assert "<h3>Joint map</h3>" in sec and "<h3>Workspace map</h3>" in sec
    caps = [_html.unescape(c) for _, c in FIG_RE.findall(_section(text, "map"))]
    assert len(caps) == 2
    assert "two-joint map" in caps[0] and "“medium”" in caps[0]
    assert "workspace map" in caps[1] and "plane z = 250 mm (top view, World X right, Y up)" in caps[1]
    assert "excluded by the keep-out (robot column r = 150 mm" in caps[1]
    assert "excluded by the keep-out" in sec
    for b64 in IMG_RE.findall(_section(text, "map")):
        img = matplotlib.image.imread(io.BytesIO(base64.b64decode(b64)))
        assert img.shape[0] > 100 and float(img.std()) > 0.01


def test_demo_report_inputs_failures_and_life_data(demo_report):
    import html as _html

    text, _ = demo_report
    inputs = _html.unescape(_section(text, "inputs"))
    assert inputs.count("tool (relative to the faceplate): position (mm)") == 1  # the tool once, as written
    assert "model tool transform" not in inputs and "(0.00, 0.00, 100.00)" in inputs
    life = _html.unescape(_section(text, "lifetime"))
    assert "failure_log_synthetic.csv (SYNTHETIC example data)" in life
    assert "accuracy_checks_synthetic.csv (SYNTHETIC example data)" in life
    for cap in (c for _, c in FIG_RE.findall(_section(text, "lifetime"))):
        assert "SYNTHETIC example data" in _html.unescape(cap)
    assert "Laplace test" in life and "HPP: no significant trend" in life
    assert "NHPP shape β" in life and "degradation gain g" in life and "β (relative growth)" not in life
    # R(t) of every target, each with its own calibration row
    for name in ("compact", "medium", "extended"):
        assert f"calibrations, “{name}” (h)" in life


# ----------------------------------------------------------------------------- warnings
def _res(method, r, ci=None, model="exact kinematics", samples=None):
    return ReliabilityResult(method, r, ci, samples=samples, model=model, target="t")


def test_agreement_warning_when_analytic_is_outside_the_mc_interval():
    from kinrel.report import run as rep
    mc = _res("mc", 0.955, (0.95, 0.96), samples=10**5)
    far = _res("analytic", 0.93, model="first-order Gaussian")
    near = _res("analytic", 0.952, model="first-order Gaussian")
    (w,) = rep._agreement_warnings([far, mc])
    assert w.startswith("first-order model unreliable here") and "0.930000" in w and "[0.950000, 0.960000]" in w
    assert rep._agreement_warnings([near, mc]) == []


def test_interval_not_reached_warning():
    from kinrel.report import run as rep
    r = _res("mc", 0.9, (0.89, 0.91), samples=5000)
    (w,) = rep._interval_warnings(r, {"ci_half_width": 1e-3})
    assert w.startswith("interval not reached") and "1.00e-02" in w
    assert rep._interval_warnings(r, {"ci_half_width": 0.02}) == []
    assert rep._interval_warnings(r, {"samples": 5000, "ci_half_width": 1e-3}) == []


def test_singularity_warnings_on_the_fanuc_arm():
    from kinrel.report import run as rep
    study = load_study(EXAMPLES / "fanuc_lrmate200id7l_insertion.toml")
    # J5 = 2 deg: J4 and J6 nearly aligned (wrist singularity)
    s = rep._singularity(study.model, np.radians([0, 30, -60, 0, -2, 0]))
    assert s["wrist_deg"] == pytest.approx(2.0, abs=1e-9)
    ws = rep._singularity_warnings(s)
    assert any(w.startswith("near a singularity") and "J5" in w for w in ws)
    # a comfortable configuration: no warning
    s = rep._singularity(study.model, study.target("compact").q)
    assert rep._singularity_warnings(s) == []


# ----------------------------------------------------------------------------- CLI
def test_cli_report_json(tmp_path, capsys):
    from kinrel.cli import report as cli_report

    parser = argparse.ArgumentParser(prog="kinrel")
    sub = parser.add_subparsers(dest="command")
    cli_report.register(sub)
    out = tmp_path / "r.html"
    args = parser.parse_args(["report", str(PLANAR), "-o", str(out), "--json", "--methods", "analytic",
                              "--cloud-samples", "200", "--dpi", "40"])
    assert args.func(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["report"] == str(out) and out.exists()
    assert [r["method"] for r in data["results"]] == ["analytic"]
    with pytest.raises(KinrelError, match="--samples"):
        args = parser.parse_args(["report", str(PLANAR), "-o", str(out), "--samples", "0"])
        args.func(args)


def test_cli_report_through_main(tmp_path, capsys):
    from kinrel.cli import main
    out = tmp_path / "m.html"
    assert main(["report", str(PLANAR), "-o", str(out), "--methods", "analytic", "--cloud-samples", "0"]) == 0
    assert "report:" in capsys.readouterr().out and out.exists()
    assert main(["report", str(tmp_path / "missing.toml")]) == 2


# ----------------------------------------------------------------------------- Chromium
_PROBE = """<pre id="kinrel-probe"></pre><script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var info = imgs.map(function (i) { return [i.complete, i.naturalWidth, i.naturalHeight]; });
  document.getElementById("kinrel-probe").textContent = "PROBE" + JSON.stringify(info) + "ENDPROBE";
});
</script>"""


def _chromium_or_skip():
    if os.path.exists(CHROMIUM):
        return CHROMIUM
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{CHROMIUM} is missing in CI: run .ci/install-chromium.sh before the tests")
    pytest.skip(f"{CHROMIUM} is not installed (install it with .ci/install-chromium.sh); not in CI")


def _chromium(exe, *args, timeout=90):
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-extensions", "--no-first-run", "--hide-scrollbars", "--enable-logging=stderr", "--v=0", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _console_messages(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]


@pytest.mark.slow
def test_report_renders_in_headless_chromium(planar_report, tmp_path):
    exe = _chromium_or_skip()
    path, _ = planar_report
    text = path.read_text(encoding="utf-8")
    n_img = len(IMG_RE.findall(text))
    # 1) the report as written: screenshot, no console messages at all (the page has no scripts)
    shot = tmp_path / "shot.png"
    proc = _chromium(exe, f"--screenshot={shot}", "--window-size=1280,2000", path.resolve().as_uri())
    assert shot.exists(), proc.stderr[-2000:]
    assert _console_messages(proc.stderr) == []
    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (2000, 1280)
    gray = img[..., :3].mean(axis=-1)
    assert float(gray.var()) > 1e-3  # not blank
    assert (gray < 0.3).mean() > 0.01  # dark header / text rendered
    # 2) a copy with a probe script: every image decoded with its natural size
    probe = tmp_path / "probe.html"
    probe.write_text(text.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    proc = _chromium(exe, "--virtual-time-budget=5000", "--dump-dom", probe.resolve().as_uri())
    m = re.search(r"PROBE(.*?)ENDPROBE", proc.stdout)
    assert m, proc.stderr[-2000:]
    info = json.loads(m.group(1))
    assert len(info) == n_img > 0
    for complete, w, h in info:
        assert complete and w > 50 and h > 50
    bad = [ln for ln in _console_messages(proc.stderr) if "Uncaught" in ln or "rror" in ln]
    assert bad == []
    shutil.copy(shot, tmp_path / "kept.png")  # for a human look when debugging (tmp_path is kept by pytest)


def test_report_draws_the_studys_map(tmp_path):
    """A study with a [map] section gets the analytic map (paper Figure 9), matching kinrel.workspace."""
    from kinrel.report import run_study
    from kinrel.study.files import load_study
    from kinrel.study.maps import study_map

    study = load_study(EXAMPLES / "fanuc_lrmate200id7l_map.toml")
    run = run_study(study, methods=["analytic"], cloud_samples=0, map_size=12)
    m = run.reliability_map
    assert m is not None and m.reliability.shape == (12, 12)
    ref = study_map(study, size=[12, 12], method="analytic")
    np.testing.assert_array_equal(np.isnan(m.reliability), ~ref.reachable)
    np.testing.assert_allclose(m.reliability[ref.reachable], ref.reliability[ref.reachable], rtol=0, atol=0)
    from kinrel.report import render_html
    html_text = render_html(run)
    assert 'id="map"' in html_text and "Reliability map" in html_text


def test_measured_data_enter_the_report_in_the_tool_frame(tmp_path, capsys):
    """World-frame measurements become tool-frame deviations; the CLI adds the measured-vs-model section."""
    from kinrel.cli import main
    from kinrel.geometry.kinematics import fk
    from kinrel.report import measured_deviations
    from kinrel.study.files import load_study

    study = load_study(EXAMPLES / "planar_2r_table9.toml")
    t = study.targets[0]
    R = fk(study.model, t.q)[:3, :3]
    rng = np.random.default_rng(4)
    D = rng.normal(scale=[3e-4, 1e-4, 0.0], size=(40, 3))  # known tool-frame deviations
    D -= D.mean(axis=0)
    P = fk(study.model, t.q)[:3, 3] + D @ R.T
    f = tmp_path / "m.csv"
    f.write_text("pose_id,x,y,z\n" + "\n".join(f"table9,{float(x) * 1e3!r},{float(y) * 1e3!r},{float(z) * 1e3!r}" for x, y, z in P))
    np.testing.assert_allclose(measured_deviations(study, "table9", f), D, atol=1e-12)
    out = tmp_path / "r.html"
    code = main(["report", str(EXAMPLES / "planar_2r_table9.toml"), "-o", str(out), "--methods", "analytic",
                 "--cloud-samples", "0", "--measured", f"table9={f}"])
    assert code == 0 and 'id="measurement"' in out.read_text()
    assert main(["report", str(EXAMPLES / "planar_2r_table9.toml"), "--measured", "table9"]) == 2
    assert "TARGET=FILE" in capsys.readouterr().err


_ONLY = "<style>header{display:none}section{display:none}section#%s{display:block}</style></head>"


@pytest.mark.slow
def test_demo_report_sections_render_in_chromium(tmp_path):
    """``make demo``'s report (python -m kinrel.cli.demo): one screenshot per section, each rendered and not blank.

    The screenshots go to ``tmp_path`` (pytest keeps the last runs) and, when
    ``KINREL_SCREENSHOTS`` names a folder, there too, for a human look.
    """
    from kinrel.cli import demo

    exe = _chromium_or_skip()
    path = tmp_path / "demo.html"
    assert demo.main(["-o", str(path)]) == 0
    text = path.read_text(encoding="utf-8")
    ids = re.findall(r'<section id="([a-z0-9-]+)">', text)
    assert {"summary", "inputs", "results", "map", "lifetime", "notes"} <= set(ids)
    keep = os.environ.get("KINREL_SCREENSHOTS")
    for sid in ids:
        page = tmp_path / f"{sid}.html"
        page.write_text(text.replace("</head>", _ONLY % sid, 1), encoding="utf-8")
        shot = tmp_path / f"{sid}.png"
        proc = _chromium(exe, f"--screenshot={shot}", "--window-size=1280,3600", page.resolve().as_uri())
        assert shot.exists(), proc.stderr[-2000:]
        assert _console_messages(proc.stderr) == []
        img = matplotlib.image.imread(shot)[..., :3]
        gray = img.mean(axis=-1)
        assert (gray < 0.5).mean() > 5e-4, sid  # text drawn
        used = np.flatnonzero((np.abs(gray - gray[-1, 0]) > 0.02).any(axis=1))  # rows other than the background
        assert used.size, sid
        n_fig = len(FIG_RE.findall(_section(text, sid)))
        if n_fig:  # the figures are in the picture: many rows of drawn pixels
            assert used.size > 250 * min(n_fig, 3), (sid, used.size)
        crop = img[: min(img.shape[0], used.max() + 40)]
        matplotlib.image.imsave(shot, crop)
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, Path(keep) / shot.name)


def test_measured_spread_orders_of_magnitude_below_the_model_warns():
    """Repeatability-sized measurements (~100 x below the model sigma): a warning, an inset, log variance bars."""
    study = load_study(PLANAR)
    t = study.targets[0]
    run = rep.run_study(study, methods=["analytic"], cloud_samples=0)
    sd = float(np.sqrt(np.linalg.eigvalsh(run.targets[0].distribution.position_cov).max()))
    D = np.random.default_rng(2).normal(scale=[sd / 100, sd / 300, 0.0], size=(50, 3))
    run = rep.run_study(study, methods=["analytic"], cloud_samples=0, measured={t.name: D})
    text = rep.render_html(run, dpi=40)
    import html as _html

    plain = _html.unescape(text)
    ratio = sd / float(np.sqrt(np.linalg.eigvalsh(np.cov(D, rowvar=False)).max()))
    assert f"the model σ is {ratio:.3g} × the measured σ" in plain
    assert plain.count("the model σ is") == 2  # under the target and in the measured-vs-model section


@pytest.mark.slow
def test_demo_finds_the_examples_and_writes_its_report(tmp_path, capsys):
    """``make demo`` (python -m kinrel.cli.demo) reads examples/ of the checkout and writes one report."""
    from kinrel.cli import demo

    assert demo.STUDY == EXAMPLES / "fanuc_lrmate200id7l_insertion.toml" and demo.STUDY.is_file()
    out = tmp_path / "demo.html"
    assert demo.main(["-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert 'id="lifetime"' in text and IMG_RE.search(text)
    assert "<h3>Joint map</h3>" in text and "<h3>Workspace map</h3>" in text
    assert "report written to" in capsys.readouterr().out
