"""The ``stlc`` command: argument parsing, exit codes and error display, nothing more.

Each subcommand is a module in :mod:`stlc.commands` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``.  Modules are imported to build the parser,
so they keep heavy imports inside ``run``.

Exit codes: 0 success / certified, 1 not certified or violated, 2 input error, 3 internal error.
A traceback is shown only with ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from typing import Sequence

from ._version import __version__
from .errors import EXIT_INPUT, EXIT_INTERNAL, StlcError

#: top-level import name -> the distribution to reinstall (the required dependencies)
DEPENDENCIES = {"lark": "lark", "numpy": "numpy", "scipy": "scipy", "sympy": "sympy", "jinja2": "jinja2",
                "matplotlib": "matplotlib", "yaml": "pyyaml", "markupsafe": "jinja2"}

#: subcommand modules, in the order ``stlc --help`` lists them
COMMANDS = ("parse", "models", "compile", "monitor", "simulate", "falsify", "certify", "check", "report",
            "compare", "sweep", "diff")


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors with exit code 2 in our diagnostic form."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        sys.stderr.write(f"stlc: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stlc", description="Certified disturbance bounds for STL tasks.")
    parser.add_argument("--version", action="version", version=f"stlc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"stlc.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stlc.commands.{name}":
                continue  # not built yet
            raise
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        p.add_argument("--debug", action="store_true", help="show tracebacks for internal errors")
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    debug = getattr(args, "debug", False)
    try:
        return int(args._run(args))
    except StlcError as err:
        if debug:
            traceback.print_exc()
        sys.stderr.write(err.render() + "\n")
        return err.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("stlc: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except ImportError as exc:
        missing = (getattr(exc, "name", None) or "").split(".")[0]
        if missing not in DEPENDENCIES:
            return _internal(exc, debug)
        if debug:
            traceback.print_exc()
        sys.stderr.write(f"stlc: missing dependency '{missing}' — reinstall with "
                         f"pip install stlc (or pip install {DEPENDENCIES[missing]})\n"
                         "hint: this is an installation problem, not an input error in your files\n")
        return EXIT_INPUT
    except Exception as exc:  # an internal error: a bug in stlc, not in the input
        return _internal(exc, debug)


def _internal(exc: BaseException, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    sys.stderr.write(f"stlc: internal error: {type(exc).__name__}: {exc}\n"
                     "hint: this is a bug in stlc; rerun with --debug for the traceback and "
                     "report it\n")
    return EXIT_INTERNAL
