"""Report: publication-quality figures (matplotlib) and the self-contained HTML report of a study.

The figures need matplotlib; importing this package imports it. Layers inside, bottom up:

* :mod:`~kinrel.report.style` — colours, rcParams (:data:`STYLE`), tool-frame :data:`PLANES`,
  :func:`save_figure` / :func:`figure_png` / :func:`figure_svg`;
* the figures, one family a module, each a function that draws one
  :class:`matplotlib.figure.Figure` from plain arrays or result objects and returns it
  (no pyplot state, nothing shown; the paper's figure numbers in brackets):
  :mod:`~kinrel.report.clouds` — :func:`pose_cloud` (8, 10), :func:`pose_cloud_3d` (12),
  :func:`pose_cloud_views`, :func:`pose_cloud_panel` (8: targets side by side, one scale),
  :func:`ellipse_parameters`, :func:`tolerance_sections`;
  :mod:`~kinrel.report.comparison` — :func:`method_comparison` (11, 1 − R on a log axis and the
  difference from the analytic value), :func:`convergence`, :func:`importance_factors`,
  :func:`measured_vs_model` (15), :func:`variance_comparison` (16), :func:`sigma_ratio`;
  :mod:`~kinrel.report.mapfigs` — :func:`reliability_map` (17, with keep-out cells and the
  boundary-maximum check :func:`boundary_note`), :func:`reliability_surface` (9);
  :mod:`~kinrel.report.lifefigs` — :func:`failure_curve` (with the trend test's verdict),
  :func:`equal_count_bins`, :func:`reliability_over_time`, :func:`reliability_forecasts` (14);
* :mod:`~kinrel.report.run` — :func:`run_study`: the estimators, pose clouds, checks and life
  data a report shows (:class:`StudyRun`);
* :mod:`~kinrel.report.markup` and :mod:`~kinrel.report.html` — :func:`render_html`,
  :func:`build_report`, :func:`write_report`. Every figure of a report is numbered
  ("Figure k.") and captioned, in the order it appears.
"""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.report.clouds": [
        "ellipse_parameters", "pose_cloud", "pose_cloud_3d", "pose_cloud_panel", "pose_cloud_views",
        "tolerance_sections",
    ],
    "kinrel.report.comparison": [
        "convergence", "importance_factors", "measured_vs_model", "method_comparison", "sigma_ratio", "variance_comparison",
    ],
    "kinrel.report.html": ["build_report", "render_html", "write_report"],
    "kinrel.report.lifefigs": ["equal_count_bins", "failure_curve", "reliability_forecasts", "reliability_over_time"],
    "kinrel.report.mapfigs": ["boundary_note", "reliability_map", "reliability_surface"],
    "kinrel.report.run": [
        "LifetimeData", "StudyRun", "TargetRun", "available_methods", "default_methods", "measured_deviations",
        "pose_cloud_samples", "pose_cloud_with_membership", "run_study",
    ],
    "kinrel.report.style": ["PLANES", "STYLE", "figure_png", "figure_svg", "save_figure"],
})
