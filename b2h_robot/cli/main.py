"""Entry point of the ``b2h-robot`` console script.

Each subcommand is one module in this package that defines ``NAME`` (the subcommand), ``HELP`` (a
one-line summary shown by ``b2h-robot --help``), ``DESCRIPTION`` (optional, longer help),
``add_arguments(parser)`` and ``run(args) -> int``.  Modules import their heavy dependencies inside
``run`` so that ``--help`` stays fast and works with only the runtime dependencies installed.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pickle
import pkgutil
import sys
import zipfile
from types import ModuleType
from typing import Any

import b2h_robot
import b2h_robot.cli as _cli_pkg
from b2h_robot.common.signals import ignore_signals_while_exiting

_SKIP = {"main"}

#: What a user's input raises (a missing, unwritable or unreadable file, a wrong value, a file that is not what its
#: name says): one line naming it and exit 2, not a traceback.  ``B2H_TRACEBACK=1`` re-raises to show where.
_USER_ERRORS = (OSError, ValueError, EOFError, RuntimeError, pickle.UnpicklingError, zipfile.BadZipFile)
TRACEBACK_ENV = "B2H_TRACEBACK"


def _user_error(e: BaseException) -> str | None:
    """The one-line message for an error a user's input caused (None: a bug; let it show its traceback)."""
    if not (isinstance(e, _USER_ERRORS) or type(e).__module__.startswith("onnxruntime")):
        return None
    text = str(e).strip() or type(e).__name__
    plain = isinstance(e, (OSError, ValueError)) and not isinstance(e, UnicodeError)
    return text if plain else f"{type(e).__name__}: {text}"


def _command_modules() -> list[ModuleType]:
    mods = []
    for info in pkgutil.iter_modules(_cli_pkg.__path__):
        if info.name in _SKIP or info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"b2h_robot.cli.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return sorted(mods, key=lambda m: m.NAME)


class ExactArgumentParser(argparse.ArgumentParser):
    """An argument parser that takes options only as spelled in full: an abbreviation (``--time-budget`` for
    ``--time-budget-min``, ``--new`` for ``--new-baud``) is an error that names it, not a silent guess at which
    option was meant. Subcommands' parsers (and theirs, ``hw``'s actions) are of this class too: argparse makes
    a subparser of the class of the parser that holds it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = ExactArgumentParser(
        prog="b2h-robot",
        description="Expressive robot hands from arm motion: Body2Hands finger prediction, "
        "retargeting to robot hands, servo buses and MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=f"b2h-robot {b2h_robot.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=getattr(mod, "DESCRIPTION", mod.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The console script (``argv`` None: the process's own arguments, and the process ends after it) or a call
    with a list of arguments (tests, other programs: their signal handlers are left alone)."""
    code = _main(argv)
    if argv is None:
        ignore_signals_while_exiting()
    return code


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args._program = argv is None  # the process ends after the command (run: its own handlers give way to ignoring)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        msg = _user_error(e)
        if msg is None or os.environ.get(TRACEBACK_ENV):
            raise
        print(f"b2h-robot {args.command}: {msg}", file=sys.stderr)
        print(f"  ({TRACEBACK_ENV}=1 shows the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
