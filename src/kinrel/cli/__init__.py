"""The ``kinrel`` command line: a thin layer that parses, calls one library function, formats.

Each sub-command lives in its own module of this package exposing
``register(subparsers)``; it adds its parser and sets ``func`` (args -> exit code).
User errors (:class:`kinrel.KinrelError`) print one line ``kinrel: error: ...`` and exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import warnings

from kinrel._core.validation import KinrelError, KinrelWarning

# Sub-command modules, in the order they appear in ``kinrel --help``.
_COMMANDS = (
    "robots",
    "fk",
    "ik",
    "assess",
    "sensitivity",
    "map",
    "best",
    "trajectory",
    "forecast",
    "weibull",
    "nhpp",
    "iso9283",
    "compare",
    "fit_errors",
    "calibrate",
    "report",
    "demo",
    "fleet",
    "serve",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: one line, exit 2
        self.print_usage(sys.stderr)
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kinrel", description="Geometric reliability of industrial robot arms.")
    from kinrel import __version__

    parser.add_argument("--version", action="version", version=f"kinrel {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f".{name}", __name__).register(sub)
    return parser


#: an error line quotes at most this many characters of any one word (a pasted field, a file's line)
_MAX_WORD = 160
_LONG_WORD = re.compile(r"\S{%d,}" % (_MAX_WORD + 1))


def _bounded(message: str) -> str:
    """``message`` on one line with every run of more than ``_MAX_WORD`` non-blank characters cut."""
    one = " ".join(str(message).split())
    return _LONG_WORD.sub(lambda m: f"{m.group(0)[:_MAX_WORD - 20]}... ({len(m.group(0)):,} characters)", one)


def _warning_line(w) -> str | None:
    """What a user sees of a warning raised during a command (None: not for users)."""
    if issubclass(w.category, ResourceWarning):
        return None  # an unclosed file is a bug of kinrel's, not something a user can act on
    if issubclass(w.category, RuntimeWarning) and not issubclass(w.category, KinrelWarning):  # numpy's float traps
        return f"numerical trouble in the computation ({w.message}); some values may be inf or NaN"
    return _bounded(str(w.message))


#: the largest counts a command line takes: beyond them a run cannot finish in a working day (or exhausts memory)
_COUNT_CAPS = {"samples": 10**10, "points": 1_000_000, "draws": 100_000_000, "cloud_samples": 1_000_000, "bootstrap": 100_000,
               "starts": 100_000, "max_chunks": 10**9, "chunk_size": 10**9}

_POSITIONAL = {"study", "robot", "log", "files", "data", "pose", "joints", "file"}


def _check_args(args) -> None:
    """Options every command shares the meaning of (checked once here)."""
    for dest, value in vars(args).items():
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and "\x00" in v:  # no file name or value holds a NUL (os calls refuse it)
                raise KinrelError(f"{'--' + dest.replace('_', '-') if dest not in _POSITIONAL else dest}: "
                                  "expected text without NUL characters")
    for dest, cap in _COUNT_CAPS.items():
        v = getattr(args, dest, None)
        if isinstance(v, int) and not isinstance(v, bool) and v > cap:
            raise KinrelError(f"--{dest.replace('_', '-')}: {v if v < 10**12 else f'about 10^{len(str(v)) - 1}'} is more "
                              f"than a run can finish (at most {cap:,}); ask for less")
    seed = getattr(args, "seed", None)
    if seed is not None and not isinstance(seed, bool) and isinstance(seed, int) and seed < 0:
        raise KinrelError(f"--seed: expected an integer >= 0, got {seed}")


def _few_poses(args) -> bool:
    """Whether the command's work is a few poses (its parser's ``few_poses(args)``: ``fk`` of one
    configuration, ``ik`` of one pose with at most the default starts).

    Then, in a process of its own (:func:`main` reading ``sys.argv``, before Numba is imported),
    the kernels run as the Python they are written in (``NUMBA_DISABLE_JIT``): the same
    operations in the same order, so the same bits (tests/test_cli_kinematics.py compares them),
    in about a millisecond, where loading the compiled kernels from the cache costs Numba's
    first-use initialisation, 0.3-0.4 s (its registries, and SciPy's linear algebra, imported
    to find a BLAS). A batch (``--csv``) is compiled as usual.
    """
    few = getattr(args, "few_poses", None)
    return bool(few is not None and few(args))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None and "numba" not in sys.modules and _few_poses(args):
        os.environ.setdefault("NUMBA_DISABLE_JIT", "1")  # this process only: it computes one command and exits
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                _check_args(args)
                return int(args.func(args) or 0)
            finally:
                seen = set()
                for w in caught:
                    line = _warning_line(w)
                    if line is not None and line not in seen:
                        seen.add(line)
                        sys.stderr.write(f"kinrel: warning: {line}\n")
    except KinrelError as exc:
        sys.stderr.write(f"kinrel: error: {_bounded(exc)}\n")
        return 2
    except MemoryError:
        sys.stderr.write("kinrel: error: out of memory: the input or the requested work is too large for this machine; "
                         "reduce it (fewer rows, a coarser grid, fewer samples)\n")
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        sys.stderr.write("kinrel: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
