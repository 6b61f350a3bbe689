"""Helpers shared by the sub-command modules (argument parsing and formatting only)."""
from __future__ import annotations

import csv
import io
import sys

import numpy as np

from kinrel._core.display import ProgressBar
from kinrel._core.jsonio import dump_json  # noqa: F401  (the commands' JSON writer)
from kinrel._core.validation import KinrelError


def read_numeric_csv(path: str, name: str, ncols: int) -> np.ndarray:
    """Rows of ``ncols`` numbers from a CSV file (``-`` = stdin); an optional header row is skipped."""
    try:
        if path == "-":
            text = sys.stdin.read()
        else:
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
    except OSError as exc:
        raise KinrelError(f"{name}: cannot read {path!r} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise KinrelError(f"{name}: {path!r} is not UTF-8 text (byte {exc.start}); give a CSV file of numbers") from None
    rows = []
    reader = csv.reader(io.StringIO(text))
    lineno = 0
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise KinrelError(f"{name}: line {reader.line_num}: not a CSV row of numbers ({exc})") from None
        lineno = reader.line_num
        cells = [c.strip() for c in row if c.strip() != ""]
        if not cells or cells[0].startswith("#"):
            continue
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            if not rows and lineno == 1 or (not rows and all(not _isnum(c) for c in cells)):
                continue  # header
            raise KinrelError(f"{name}: line {lineno}: expected {ncols} numbers, got {','.join(cells)!r}") from None
        if len(vals) != ncols:
            raise KinrelError(f"{name}: line {lineno}: expected {ncols} values, got {len(vals)}")
        if not all(np.isfinite(vals)):
            raise KinrelError(f"{name}: line {lineno}: expected finite numbers, got {','.join(cells)!r}")
        rows.append(vals)
    if not rows:
        raise KinrelError(f"{name}: {path!r} holds no data rows")
    return np.array(rows)


def _isnum(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def add_robot_argument(parser) -> None:
    """The ROBOT argument (a catalogue name, a study file or a URDF) and the URDF chain's --base/--tip."""
    from kinrel.geometry.robots import robot_names

    parser.add_argument("robot", metavar="ROBOT",
                        help=f"catalogue name ({', '.join(robot_names())}), a study file (.toml: its robot, tool and "
                        "base) or a URDF (.urdf)")
    add_urdf_link_options(parser)


def add_urdf_link_options(parser) -> None:
    parser.add_argument("--base", metavar="LINK", help="URDF: the chain's first link (default: the tree's root)")
    parser.add_argument("--tip", metavar="LINK",
                        help="URDF: the chain's last link (default: the end of the one chain of moving joints)")


def robot_kind(spec: str) -> str:
    """``"study"``, ``"urdf"`` or ``"catalogue"``: what a ROBOT argument names."""
    import os

    from kinrel.geometry.robots import robot_names

    suffix = os.path.splitext(spec)[1].lower()
    if suffix == ".toml":
        return "study"
    if suffix in (".urdf", ".xml", ".xacro"):
        return "urdf"
    if spec in robot_names() or not os.path.isfile(spec):
        return "catalogue"
    with open(spec, "rb") as fh:
        head = fh.read(512).lstrip()
    return "urdf" if head.startswith(b"<") else "study"


def resolve_robot(spec: str, *, base: str | None = None, tip: str | None = None):
    """The :class:`~kinrel.geometry.RobotModel` a ROBOT argument names, and the study when it is one (else None)."""
    from kinrel.geometry.robots import get_robot, robot_names

    kind = robot_kind(spec)
    if kind != "urdf":
        for flag, value in (("--base", base), ("--tip", tip)):
            if value is not None:
                raise KinrelError(f"{flag}: only for a URDF robot (.urdf); {spec!r} is a {kind} "
                                  f"{'file' if kind == 'study' else 'name'}")
    if kind == "study":
        from kinrel.study.files import load_study

        study = load_study(spec)
        return study.model, study
    if kind == "urdf":
        from kinrel.geometry.urdf import read_urdf

        return read_urdf(spec, base_link=base, tip_link=tip), None
    if spec not in robot_names():
        raise KinrelError(f"robot: expected one of {', '.join(robot_names())} (the catalogue), a study file (.toml) "
                          f"or a URDF (.urdf); got {spec!r}")
    return get_robot(spec), None


def get_model(args):
    model, _ = resolve_robot(args.robot, base=getattr(args, "base", None), tip=getattr(args, "tip", None))
    if getattr(args, "mechanical", False):
        model = model.with_joint_convention("mechanical")
    return model


def joint_factors(model, deg: bool) -> np.ndarray:
    """Per joint, the factor from the command line's unit to SI: deg -> rad for revolute joints, mm -> m for
    prismatic ones with ``--deg`` (plain units otherwise: rad, m), shape (n,)."""
    if not deg:
        return np.ones(model.n)
    return np.where(model.prismatic, 1e-3, np.pi / 180.0)


class progress_bar(ProgressBar):
    """A terminal progress bar fed by estimators' progress dicts; silent when not a TTY.

    Shows only for runs longer than a second. Usable as the ``progress`` callable (the
    library's :class:`kinrel._core.display.ProgressBar`, ``tqdm.auto``, gated on a terminal).
    """

    def __init__(self, enabled: bool = True, min_seconds: float = 1.0):
        super().__init__(enabled and sys.stderr.isatty(), min_seconds)


def study_inputs(path, study=None) -> list:
    """The files a command reads for a study: the study file and every existing file its values name
    (``urdf``, ``accuracy_checks``, ...; relative to the study's folder), none of which an output may replace."""
    import os
    from collections.abc import Mapping

    out = [path]
    if study is None:
        return out
    base = os.path.dirname(os.path.abspath(path))

    def walk(v, depth=0):
        if depth > 20:
            return
        if isinstance(v, Mapping):
            for x in v.values():
                walk(x, depth + 1)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x, depth + 1)
        elif isinstance(v, str) and 0 < len(v) < 4096 and "\n" not in v and "\x00" not in v:
            p = os.path.join(base, v)
            try:
                if os.path.isfile(p):
                    out.append(p)
            except (OSError, ValueError):
                pass

    walk(getattr(study, "raw", None))
    return out


def check_output_file(path, inputs, name: str = "--out"):
    """:func:`kinrel._core.files.check_output_path` for a command's output file (before any work is done)."""
    from kinrel._core.files import check_output_path

    return check_output_path(path, inputs=[p for p in inputs if p], name=name)


def check_output_dir(path, inputs, name: str = "--out"):
    """An output directory: an existing directory, or a new one whose parent exists; never an input file."""
    from pathlib import Path

    try:
        return _check_output_dir(Path(path), inputs, name)
    except OSError as exc:
        raise KinrelError(f"{name}: cannot write {str(path)[:120]!r} ({exc.strerror or exc})") from None


def _check_output_dir(p, inputs, name: str):
    from pathlib import Path

    for src in inputs:
        if src and str(src) != "-" and Path(src).resolve() == p.resolve():
            raise KinrelError(f"{name}: {str(p)!r} is an input of this command; choose another output")
    if p.exists() and not p.is_dir():
        raise KinrelError(f"{name}: {str(p)!r} exists and is not a directory; give FILE.csv, FILE.npz or a directory")
    if not p.exists():
        parent = p.resolve().parent
        if not parent.is_dir():
            raise KinrelError(f"{name}: the directory {str(parent)!r} does not exist; create it first")
    import os

    if not os.access(p if p.exists() else p.resolve().parent, os.W_OK):
        raise KinrelError(f"{name}: cannot write in {str(p)!r} (permission denied)")
    return p


#: the most samples a command line run takes: 10^10 draws are hours of work for the sampling estimators
MAX_CLI_SAMPLES = 10**10

SAMPLES_HELP = ("a fixed budget, no stopping rule. mc, cv: exactly N draws; qmc: 16 scramblings of N/16 points "
                "rounded down to a power of 2; lhs: 16 replicates of N/16; is: N directions (each evaluated on a "
                "radial grid, so more model calls); subset: N/level_samples independent runs (at least one) of "
                "4000 samples per level, the levels as needed. The JSON's samples field says what was used")


def check_samples(args) -> None:
    """--samples: positive, a budget that can finish, and not together with a stopping target."""
    n = getattr(args, "samples", None)
    if n is None:
        return
    if n <= 0:
        raise KinrelError(f"--samples: expected a positive integer, got {n}")
    if n > MAX_CLI_SAMPLES:
        raise KinrelError(f"--samples: about 10^{len(str(n)) - 1} samples cannot finish (at most 10^10); use a stopping "
                          "target (--ci-half-width) or fewer samples")
    for flag in ("ci_half_width", "rel_ci"):
        if getattr(args, flag, None) is not None:
            raise KinrelError(f"--samples, --{flag.replace('_', '-')}: give a fixed number of samples or a stopping "
                              "target, not both")
