"""``kinrel compare``: a study's first-order model vs repeated measurements at its targets."""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json
from kinrel.cli.fit_errors import add_measurement_arguments, load_targets, registration_from_targets

HELP = "compare a study's first-order pose covariance with repeated measurements (Table 11)"

_EPILOG = """\
measurement files: see docs/measurement.md (x, y, z in mm by default); files are mapped to
targets as in 'kinrel fit-errors' (--target once per file, or pose ids = target names).
A laser tracker measures in its own frame. --frame:
  unregistered (default)  the rotation to World is unknown: only rotation-invariant figures
                          (principal variances, their divergence, RMS error, trace, normality of
                          the principal components) and an eigenvalue test (Monte Carlo p-value);
  world                   the file is in the robot's World frame: full comparison in the tool
                          frame (per-axis variances, principal-axis angles, likelihood-ratio test);
  fit                     register the file's frame to World from the pose barycentres and the
                          nominal target positions (3 or more targets), then as 'world'.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("compare", help=HELP, description=HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_measurement_arguments(p)
    p.add_argument("--frame", default="unregistered", choices=("unregistered", "world", "fit"),
                   help="frame of the measurements (default unregistered)")
    p.add_argument("--orientation", action="store_true",
                   help="compare orientations too (file a, b, c or 3+ reflectors)")
    p.add_argument("--noise-deg", type=float, metavar="S", help="isotropic orientation noise (deg), with --orientation")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    p.add_argument("--rel-tol", type=float, default=0.2, help="practically large relative discrepancy (default 0.2)")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo eigenvalue test")
    p.set_defaults(func=run)


def run(args) -> int:
    from kinrel.measurement import compare_to_model
    from kinrel.study.files import load_study

    if not (0 < args.rel_tol and math.isfinite(args.rel_tol)):
        raise KinrelError(f"--rel-tol: expected a finite number > 0, got {args.rel_tol:g}")
    if not 0 < args.alpha < 1:
        raise KinrelError(f"--alpha: expected a number in (0, 1), got {args.alpha:g}")
    study = load_study(args.study)
    names, Q, samples = load_targets(args, study, orientation=args.orientation)
    d = 6 if args.orientation else 3
    noise = None
    if args.noise_mm is not None or args.noise_deg is not None:
        for flag, v in (("--noise-mm", args.noise_mm), ("--noise-deg", args.noise_deg)):
            if v is not None and not (v >= 0 and np.isfinite(v)):
                raise KinrelError(f"{flag}: expected a number >= 0, got {v}")
        if args.noise_deg is not None and not args.orientation:
            raise KinrelError("--noise-deg: only with --orientation")
        noise = np.zeros((d, d))
        noise[:3, :3] = np.eye(3) * ((args.noise_mm or 0.0) * 1e-3) ** 2
        if d == 6:
            noise[3:, 3:] = np.eye(3) * math.radians(args.noise_deg or 0.0) ** 2
    reg = None
    frame = args.frame
    if frame == "fit":
        reg = registration_from_targets(study, Q, samples)
        frame = "world"
    pos = [s[:, :3] for s in samples]
    ori = [s[:, 3:] for s in samples] if args.orientation else None
    result = compare_to_model(study, names, pos, ori, frame=frame, registration=None if reg is None else reg.transform,
                              noise_cov=noise, alpha=args.alpha, rel_tol=args.rel_tol, seed=args.seed)
    if args.json:
        out = result.to_dict()
        out["registration_rms"] = None if reg is None else reg.rms * 1e3
        dump_json(out)
        return 0
    sys.stdout.write(result.table() + "\n")
    if reg is not None:
        sys.stdout.write(f"frame registered from the targets (RMS {reg.rms * 1e3:.4g} mm)\n")
    return 0
