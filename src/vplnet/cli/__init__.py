"""The ``vplnet`` command line: a thin layer that parses, calls the library and prints.

Each subcommand is one module of this package with ``add(subparsers)``, which declares its
arguments and sets ``func``, and ``run(args) -> int``; the library does the work (the
optional extras -- OpenCV, MuJoCo, matplotlib, rosbridge, Dask -- are imported only when a
command needs them).  What the commands share (errors, argument types, the data set and
model options, the loader of a DATASET or the synthetic set) is in ``_common``.

Exit codes, one rule for every command: 0 done; 2 bad usage -- the command line is wrong
(an option, its value, options that do not go together or that ask for what the set lacks,
argparse's errors included; a path that is missing or of the wrong kind; an output refused
for its place: over an input, a folder where a file goes, a folder not empty without
``--overwrite``, a folder that does not exist), found before any work
(:class:`_common.UsageError`, and argparse through :class:`_common.Parser`); 1 a failed run
-- the command is well formed but an input is refused for what it holds (a labels.csv, an
image, a model, window.json or results file; a set that yields one class) or the work
fails (:class:`_common.RunError`, and any other exception); 128 + N when stopped by signal
N (130: Ctrl-C).  Either is one line on stderr, ``vplnet COMMAND: error: ...``; set the
environment variable ``VPLNET_TRACEBACK=1`` to see a failed run's traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

# messages name files and classes: printed without raw escapes
from vplnet._text import printable as _printable
from vplnet._version import __version__
from vplnet.cli import _common

__all__ = ["main"]

# the subcommands in the order ``vplnet --help`` lists them; each is a module of this package
_COMMANDS = ("demo", "train", "evaluate", "sweep", "report", "predict", "inspect", "data", "live",
             "collect", "sim")


def _build_parser() -> argparse.ArgumentParser:
    parser = _common.Parser(
        prog=_common.PROG,
        description=("View-based recognition for a robot hand camera: the VPL classifier "
                     "of Heidemann & Ritter (2003)."),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND",
                                       required=True)
    for name in _COMMANDS:
        importlib.import_module(f"vplnet.cli.{name}").add(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``vplnet`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 2 bad usage, 1 the run failed, 130 interrupted (see the
        module's docstring).
    """
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else 2

    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(args.command)
            return int(args.func(args))
    except _common.UsageError as exc:
        print(f"{_common.PROG} {args.command}: error: {_printable(exc)}", file=sys.stderr)
        return 2
    except _common.RunError as exc:
        print(f"{_common.PROG} {args.command}: error: {_printable(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{_common.PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a failed run: one line, no traceback unless asked for
        if os.environ.get("VPLNET_TRACEBACK"):
            raise
        print(f"{_common.PROG} {args.command}: error: {type(exc).__name__}: {_printable(exc)} "
              "(set VPLNET_TRACEBACK=1 for the traceback)", file=sys.stderr)
        return 1


def _warning_printer(command):
    """``warnings.showwarning`` for a run: each warning once, as one line
    ``vplnet COMMAND: warning: ...`` (vplnet's own without their class name)."""

    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = _printable(message)
        if not category.__module__.startswith("vplnet"):
            text = f"{category.__name__}: {text}"
        if text not in seen:
            seen.add(text)
            print(f"{_common.PROG} {command}: warning: {text}", file=sys.stderr, flush=True)

    return show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
