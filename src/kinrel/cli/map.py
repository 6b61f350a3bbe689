"""``kinrel map STUDY.toml``: a reliability map over two joints or a workspace plane.

Grid and options come from the study's ``[map]`` section (docs/maps.md); flags override.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json, progress_bar


def register(sub) -> None:
    p = sub.add_parser(
        "map",
        help="reliability map over two joints or a workspace plane",
        description="R over a grid of two joints (others fixed) or over a workspace plane at a fixed tool "
        "orientation (best IK branch per cell). Unreachable cells are NaN. Output CSV: docs/maps.md.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--grid", choices=("joints", "plane"), help="map type (default: [map].type, else joints)")
    p.add_argument("--target", metavar="NAME", help="reference configuration for the fixed joints (default: "
                   "[map].reference, else the first target)")
    p.add_argument("--joints", type=int, nargs=2, metavar=("A", "B"), help="1-based joint numbers (default 2 3)")
    p.add_argument("--range-deg", type=float, nargs=4, metavar=("LO_A", "HI_A", "LO_B", "HI_B"),
                   help="joint ranges (deg; default: the joint limits)")
    p.add_argument("--size", type=int, nargs=2, metavar=("N_A", "N_B"), help="grid size (default 50 50)")
    p.add_argument("--origin-mm", type=float, nargs=3, metavar=("X", "Y", "Z"), help="plane origin (mm)")
    p.add_argument("--axis-u", type=float, nargs=3, metavar=("X", "Y", "Z"), help="first in-plane axis (default x)")
    p.add_argument("--axis-v", type=float, nargs=3, metavar=("X", "Y", "Z"), help="second in-plane axis (default y)")
    p.add_argument("--range-mm", type=float, nargs=4, metavar=("U_LO", "U_HI", "V_LO", "V_HI"),
                   help="plane coordinate ranges (mm)")
    p.add_argument("--wpr-deg", type=float, nargs=3, metavar=("W", "P", "R"), help="tool orientation (deg)")
    p.add_argument("--method", choices=("analytic", "cv", "mc"), help="analytic (default) or Monte-Carlo corrected")
    p.add_argument("--ci-half-width", type=float, metavar="H", help="target 95%% half-width per cell (default 1e-3)")
    p.add_argument("--seed", type=int, metavar="S", help="random seed (default 0)")
    p.add_argument("--r-min", type=float, metavar="R", help="pre-screening: report the region with R >= R")
    add_scale_out(p)
    p.add_argument("--json", action="store_true", help="machine-readable summary on stdout (SI)")
    p.set_defaults(func=run)


def add_scale_out(p) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N", help="run on a local Dask cluster of N worker processes")
    g.add_argument("--scheduler", metavar="ADDR", help="run on an existing Dask cluster (tcp://host:port, or tls://host:port "
                   "with the --tls-* files); only a cluster you trust (docs/maps.md)")
    p.add_argument("--tls-ca-file", metavar="PEM", help="TLS: the cluster's certificate authority (a tls:// scheduler)")
    p.add_argument("--tls-cert", metavar="PEM", help="TLS: this client's certificate (may hold the key too)")
    p.add_argument("--tls-key", metavar="PEM", help="TLS: this client's private key")
    p.add_argument("--chunk-size", type=int, metavar="N", help="items per chunk")
    p.add_argument("--out", metavar="PATH", help="output: FILE.csv / FILE.npz, or a directory (map.csv, map.npz); "
                   "finished chunks are kept beside it for --resume")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run with the same --out")
    p.add_argument("--max-chunks", type=int, metavar="N", help="compute at most N chunks now, then stop (resumable)")


def out_paths(out: str | None, default_name: str):
    """(result file(s), chunk directory) for --out."""
    if out is None:
        return [], None
    p = Path(out)
    if p.suffix.lower() in (".csv", ".npz"):
        return [p], Path(str(p) + ".chunks")
    return [p / f"{default_name}.csv", p / f"{default_name}.npz"], p / "chunks"


def check_out(out, files, chunks, inputs) -> None:
    """Refuse outputs (result files, chunk directory) that are inputs or cannot be written, before any work."""
    from kinrel.cli._common import check_output_dir, check_output_file

    if out is None:
        return
    if Path(out).suffix.lower() in (".csv", ".npz"):
        for f in files:
            check_output_file(f, inputs)
    else:
        d = check_output_dir(out, inputs)
        if d.is_dir():
            for f in files:
                check_output_file(f, inputs)
    if chunks is not None and chunks.exists() and not chunks.is_dir():
        raise KinrelError(f"--out: the chunk directory {str(chunks)!r} exists and is not a directory; move it away")


def write_outputs(files, writer) -> None:
    """Write each result file (atomically) once the run is complete; a directory --out is created here."""
    for f in files:
        f.parent.mkdir(exist_ok=True)
        writer(f)


def execution_options(args, chunks):
    """The checked :class:`kinrel.workspace.Execution` of the scale-out flags (``chunks``: the chunk directory)."""
    from kinrel.workspace import Execution

    tls = {"ca_file": args.tls_ca_file, "cert": args.tls_cert, "key": args.tls_key}
    tls = None if all(v is None for v in tls.values()) else tls
    return Execution(chunk_size=args.chunk_size, workers=args.workers, scheduler=args.scheduler, out=chunks,
                     resume=args.resume, max_chunks=args.max_chunks, tls=tls)


def check_common(args) -> None:
    if getattr(args, "ci_half_width", None) is not None and not 0 < args.ci_half_width < 0.5:
        raise KinrelError(f"--ci-half-width: expected a number in (0, 0.5), got {args.ci_half_width:g}")
    if getattr(args, "r_min", None) is not None and not 0 <= args.r_min <= 1:
        raise KinrelError(f"--r-min: expected a number in [0, 1], got {args.r_min:g}")


def run(args) -> int:
    from kinrel.study.files import load_study
    from kinrel.study.maps import map_settings, study_map
    from kinrel.workspace import RunInterrupted

    check_common(args)
    if args.size is not None and min(args.size) <= 0:
        raise KinrelError(f"--size: expected grid sizes >= 1, got {args.size[0]} x {args.size[1]}")
    from kinrel.cli._common import study_inputs
    from kinrel.workspace.maps import check_cells

    if args.size is not None:
        check_cells(args.size)
    files, chunks = out_paths(args.out, "map")
    execution = execution_options(args, chunks)
    study = load_study(args.study)
    check_out(args.out, files, chunks, study_inputs(args.study, study))
    overrides = dict(
        kind=args.grid,
        reference=args.target,
        joints=args.joints,
        ranges=None if args.range_deg is None else np.radians(np.asarray(args.range_deg).reshape(2, 2)),
        size=args.size,
        origin=None if args.origin_mm is None else np.asarray(args.origin_mm, float) * 1e-3,
        axis_u=args.axis_u,
        axis_v=args.axis_v,
        plane_range=None if args.range_mm is None else np.asarray(args.range_mm, float).reshape(2, 2) * 1e-3,
        wpr=None if args.wpr_deg is None else np.radians(args.wpr_deg),
        method=args.method,
        ci_half_width=args.ci_half_width,
        seed=args.seed,
    )
    r_min = args.r_min if args.r_min is not None else map_settings(study).get("r_min")
    try:
        with progress_bar(enabled=True) as bar:
            m = study_map(study, execution=dataclasses.replace(execution, progress=bar), **overrides)
    except RunInterrupted as exc:
        if args.json:
            dump_json({"status": "incomplete", "message": str(exc), "chunks": exc.n_chunks,
                       "chunks_computed": len(exc.computed), "chunks_loaded": len(exc.loaded),
                       "computed_chunk_ids": list(exc.computed), "out": exc.out})
        else:
            sys.stderr.write(f"kinrel: {exc}\n")
        return 3
    write_outputs(files, lambda f: (m.to_npz if f.suffix.lower() == ".npz" else m.to_csv)(f))
    summ = m.summary(r_min)
    summ["files"] = [str(f) for f in files]
    if args.json:
        dump_json({"status": "complete", "study": study.name, **summ})
        return 0
    print_summary(study, m, summ)
    return 0


def print_summary(study, m, summ) -> None:
    deg = m.kind == "joints"
    conv = (lambda v: f"{math.degrees(v):8.2f} deg") if deg else (lambda v: f"{v * 1e3:8.1f} mm")
    n0, n1 = m.shape
    print(f"study: {study.name}  ({study.model.name})  {m.kind} map {n0} x {n1}, method {m.method}")
    print(f"  axes: {m.axis_names[0]} {conv(m.axes[0][0])} .. {conv(m.axes[0][-1])};  "
          f"{m.axis_names[1]} {conv(m.axes[1][0])} .. {conv(m.axes[1][-1])}")
    print(f"  reachable cells: {summ['reachable']} of {summ['cells']}")
    if summ["reachable"]:
        for label in ("best", "worst"):
            c = summ[label]
            print(f"  {label:<5}: R = {c['reliability']:.6f} at {m.axis_names[0]} = {conv(c[m.axis_names[0]])}, "
                  f"{m.axis_names[1]} = {conv(c[m.axis_names[1]])}"
                  + (f", branch {c['branch']}" if c["branch"] else "") + f"  (limited by {c['limiting']})")
        lc = summ["limiting_counts"]
        print(f"  limiting factor: position in {lc['position']} cells, orientation in {lc['orientation']}")
        if m.method != "analytic":
            print(f"  samples: {summ['samples_total']:,} in all, largest half-width {summ['half_width_max']:.2e}")
    if "region" in summ:
        r = summ["region"]
        print(f"  R >= {r['r_min']}: {r['cells']} cells ({100 * r['fraction_of_reachable']:.1f}% of the reachable ones)")
    md = summ["metadata"]
    print(f"  chunks: {md.get('chunks')} ({md.get('chunks_computed')} computed, {md.get('chunks_loaded')} resumed) "
          f"on {md.get('run_on')}, {md.get('elapsed_s', 0):.2f} s")
    for f in summ.get("files", []):
        print(f"  wrote {f}")
