"""The ``kinrel`` command line: a thin layer that parses, calls one library function, formats.

Each sub-command lives in its own module of this package exposing
``register(subparsers)``; it adds its parser and sets ``func`` (args -> exit code).
User errors (:class:`kinrel.KinrelError`) print one line ``kinrel: error: ...`` and exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from kinrel._core.validation import KinrelError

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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                return int(args.func(args) or 0)
            finally:
                for w in caught:
                    sys.stderr.write(f"kinrel: warning: {w.message}\n")
    except KinrelError as exc:
        sys.stderr.write(f"kinrel: error: {exc}\n")
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        sys.stderr.write("kinrel: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
