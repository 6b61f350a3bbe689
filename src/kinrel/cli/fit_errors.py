"""``kinrel fit-errors``: fit a study's error model (sigmas) to repeated measurements."""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from kinrel._core.units import ANGLE_UNITS, LENGTH_UNITS
from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json

HELP = "fit the sigmas of a study's error parameters to repeated measurements at its targets"

_EPILOG = """\
measurement files: see docs/measurement.md (x, y, z in mm by default). Each file is mapped
to a study target: with --target (once per file, in the same order as the files, each file
holding one pose) or, without it, by pose id: every pose id (or, for files without a
pose_id column, the file name without extension) must be a target name of the study.
The measurements must be in the robot's World frame (--frame world, the default) or be
registered to it from the pose barycentres and the nominal target positions
(--frame fit, needs 3 or more targets).
-o writes the fitted [errors] block (sigma_mm / sigma_deg tables) for a study file.
"""


def add_measurement_arguments(p) -> None:
    """Options shared with ``kinrel compare``."""
    p.add_argument("study", metavar="STUDY.toml", help="study file (robot, tool, error model, targets)")
    p.add_argument("files", nargs="+", metavar="MEAS.csv", help="measurement file(s)")
    p.add_argument("--target", action="append", metavar="NAME",
                   help="study target of the corresponding file (repeat once per file, in order)")
    p.add_argument("--columns", metavar="LIST",
                   help="comma-separated field of each column: pose_id, reflector, x, y, z, a, b, c, skip")
    p.add_argument("--length-unit", default="mm", choices=sorted(LENGTH_UNITS), help="length unit of the files")
    p.add_argument("--angle-unit", default="deg", choices=sorted(ANGLE_UNITS), help="angle unit of the files")
    p.add_argument("--noise-mm", type=float, metavar="S",
                   help="isotropic measurement noise, standard deviation per axis (mm)")
    p.add_argument("--json", action="store_true", help="print JSON (lengths in mm, angles in degrees)")


def register(subparsers) -> None:
    p = subparsers.add_parser("fit-errors", help=HELP, description=HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_measurement_arguments(p)
    p.add_argument("--parameters", metavar="LIST",
                   help="comma-separated parameter names and/or groups (encoder, manufacturing, misalignment, "
                        "tool, base); default: the parameters of the study's error model")
    p.add_argument("--fit-noise", action="store_true",
                   help="estimate the measurement-noise variance of each World axis as well")
    p.add_argument("--frame", default="world", choices=("world", "fit"),
                   help="frame of the measurements: world (already registered) or fit (register from the targets)")
    p.add_argument("--method", default="ml", choices=("ml", "nnls"), help="estimator (default ml)")
    p.add_argument("--bootstrap", type=int, metavar="N", help="parametric-bootstrap intervals with N replicates")
    p.add_argument("--level", type=float, default=0.95, help="interval level (default 0.95)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--cv", action="store_true", help="leave-one-target-out cross-validation")
    p.add_argument("-o", "--output", metavar="FILE", help="write the [errors] block for a study file")
    p.set_defaults(func=run)


def load_targets(args, study, *, orientation: bool = False):
    """(target names, q (K, n), samples list) from the measurement files and the mapping options."""
    from kinrel.measurement import read_measurements

    sets = [read_measurements(f, columns=args.columns, length_unit=args.length_unit, angle_unit=args.angle_unit)
            for f in args.files]
    pairs = []  # (target name, PoseMeasurements, file)
    if args.target:
        if len(args.target) != len(args.files):
            raise KinrelError(f"--target: expected one per measurement file ({len(args.files)}), got {len(args.target)}")
        for t, ms, f in zip(args.target, sets, args.files):
            if len(ms.poses) != 1:
                raise KinrelError(f"{f}: --target maps a file to one target, but the file holds {len(ms.poses)} poses "
                                  f"({', '.join(ms.pose_ids)}); drop --target to map pose ids to targets")
            pairs.append((t, ms.poses[0], f))
    else:
        for ms, f in zip(sets, args.files):
            for pm in ms.poses:
                pairs.append((pm.pose_id, pm, f))
    valid = [t.name for t in study.targets]
    seen = {}
    for t, _, f in pairs:
        if t not in valid:
            raise KinrelError(f"{f}: pose {t!r} is not a target of the study; targets: {', '.join(valid)} "
                              "(use --target NAME per file)")
        if t in seen:
            raise KinrelError(f"{f}: target {t!r} is measured twice (also in {seen[t]}); give each target once, "
                              "or name each file's target with --target")
        seen[t] = f
    names = [t for t, _, _ in pairs]
    Q = np.array([study.target(t).q for t in names])
    samples = []
    for t, pm, f in pairs:
        if orientation:
            if pm.orientations is None:
                raise KinrelError(f"{f}: pose {pm.pose_id!r} has no orientation (a, b, c columns or 3+ reflectors); "
                                  "drop --orientation to use the positions only")
            samples.append(np.concatenate([pm.positions, pm.orientations], axis=1))
        else:
            samples.append(np.array(pm.positions))
    return names, Q, samples


def registration_from_targets(study, Q, samples):
    """Register the measurement frame to World from the barycentres and the nominal targets."""
    from kinrel.geometry.kinematics import fk
    from kinrel.measurement import register_frame

    if len(samples) < 3:
        raise KinrelError(f"--frame fit: expected measurements at 3 or more targets to register the frame, "
                          f"got {len(samples)}")
    bary = np.array([s[:, :3].mean(axis=0) for s in samples])
    nominal = fk(study.model, Q, limits="ignore")[:, :3, 3]
    return register_frame(bary, nominal)


def run(args) -> int:
    from kinrel.measurement import cross_validate_robot_error_model, fit_robot_error_model
    from kinrel.study.files import load_study

    if args.bootstrap is not None and args.bootstrap < 2:
        raise KinrelError(f"--bootstrap: expected at least 2 replicates, got {args.bootstrap}")
    study = load_study(args.study)
    if args.output:
        from kinrel.cli._common import check_output_file, study_inputs

        check_output_file(args.output, study_inputs(args.study, study) + list(args.files), name="--output")
    names, Q, samples = load_targets(args, study)
    d = 3
    if args.noise_mm is not None and args.fit_noise:
        raise KinrelError("--noise-mm, --fit-noise: give a known noise or ask to fit it, not both")
    noise = None
    if args.noise_mm is not None:
        if not (args.noise_mm >= 0 and np.isfinite(args.noise_mm)):
            raise KinrelError(f"--noise-mm: expected a number >= 0, got {args.noise_mm}")
        noise = np.eye(d) * (args.noise_mm * 1e-3) ** 2
    elif args.fit_noise:
        noise = "fit"
    reg = registration_from_targets(study, Q, samples) if args.frame == "fit" else None
    parameters = args.parameters if args.parameters else study.errors.names
    kw = dict(parameters=parameters, noise_cov=noise, registration=None if reg is None else reg.transform,
              method=args.method)
    fit = fit_robot_error_model(study.model, Q, samples, uncertainty="bootstrap" if args.bootstrap else "fisher",
                                n_boot=args.bootstrap or 200, level=args.level, seed=args.seed, **kw)
    cv = cross_validate_robot_error_model(study.model, Q, samples, **kw) if args.cv else None
    if args.output:
        from kinrel._core.files import atomic_write

        try:
            with atomic_write(args.output) as fh:
                fh.write(fit.to_study_toml())
        except OSError as exc:
            raise KinrelError(f"--output: cannot write {args.output!r} ({exc.strerror})") from None
    if args.json:
        out = fit.to_dict()
        out["targets"] = names
        out["sources"] = [os.fspath(f) for f in args.files]
        out["registration_rms"] = None if reg is None else reg.rms * 1e3
        if cv is not None:
            out["cross_validation"] = {"targets": names, "deviance": [float(v) for v in cv.deviance],
                                       "expected_deviance": cv.expected_deviance,
                                       "trace_rel_error": [float(v) for v in cv.trace_rel_error]}
        dump_json(out)
        return 0
    sys.stdout.write(fit.summary() + "\n")
    sys.stdout.write(f"targets: {', '.join(names)}\n")
    if reg is not None:
        sys.stdout.write(f"frame registered from the targets (RMS {reg.rms * 1e3:.4g} mm)\n")
    if cv is not None:
        sys.stdout.write(f"cross-validation (leave one target out): held-out deviance per target "
                         f"(about {cv.expected_deviance:g} for a good model)\n")
        for t, dv, te in zip(names, cv.deviance, cv.trace_rel_error):
            sys.stdout.write(f"  {t:<16} deviance {dv:9.3f}   trace error {100 * te:+7.1f} %\n")
    if args.output:
        sys.stdout.write(f"[errors] block written to {args.output}\n")
    return 0
