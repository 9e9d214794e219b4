"""The ``qapcorr`` command line: ``qapcorr SUBCOMMAND ...``.

Subcommands live in :mod:`qapcorr.commands`, one module each, discovered at start-up into a
:class:`~qapcorr.registry.Registry` of commands, so a mistyped command gets the did-you-mean
message every other name of the package gets. Bad input
(``ValueError``, ``TypeError``, ``FileNotFoundError``, ``OSError``, ``MemoryError``) becomes one
line on stderr and exit code 2, never a traceback; Ctrl-C exits with 130 (``solve`` first prints
the incumbent the interrupted solver returned).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from types import ModuleType

from . import commands
from .registry import Registry

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors in one line (exit 2), like every other bad input.

    Given ``command_registry``, the subcommand name is checked against it, so an unknown
    command gets the registry's message (closest name, known names) instead of argparse's
    "invalid choice", which suggests nothing.
    """

    def __init__(self, *args, command_registry: Registry[ModuleType] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._command_registry = command_registry

    def _check_value(self, action, value):
        if self._command_registry is not None and action.dest == "command":
            try:
                self._command_registry.get(value)
            except ValueError as exc:
                self.error(str(exc))
            return
        super()._check_value(action, value)

    def error(self, message):  # pragma: no cover - exercised through the CLI tests
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def command_registry() -> Registry[ModuleType]:
    """The subcommand modules of :mod:`qapcorr.commands`, by their ``NAME``, in name order.

    Every module not starting with ``_`` is a command (see :mod:`qapcorr.commands`); a new
    module is picked up with no edit here.
    """
    reg: Registry[ModuleType] = Registry("command")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            mod = importlib.import_module(f"{commands.__name__}.{info.name}")
            reg.register(mod.NAME, mod)
    return reg


def build_parser() -> argparse.ArgumentParser:
    """The ``qapcorr`` parser: one subparser per registered command."""
    registry = command_registry()
    parser = _Parser(prog="qapcorr", command_registry=registry, description=(
        "Shape correspondence as an integer quadratic program: exact branch-and-bound and "
        "continuous relaxations on the same problem."))
    parser.add_argument("--version", action="version", version=f"qapcorr {_version()}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log stage timings (-v) or everything (-vv) on stderr")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="errors only: no warnings, no progress bar")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, mod in registry.items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def _exit_now_if_solver_still_running(code: int) -> None:
    """Leave at once when a cancelled HiGHS solve is still finishing an LP in the background.

    Its worker thread runs C++ code that will call back into Python; letting the interpreter
    finalise under it could crash the exit. The results are already printed and written.
    """
    import os
    import threading

    if any(t.name == "qapcorr-highs-solve" and t.is_alive() for t in threading.enumerate()):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


class _StderrHandler(logging.StreamHandler):
    """A handler on whatever ``sys.stderr`` is when a record comes.

    ``main()`` may run many times in one process (tests, notebooks), each with its own
    stderr; a handler holding the first one would write to a closed stream.
    """

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:  # StreamHandler.__init__ sets it: always sys.stderr
        pass


def _configure_logging(verbose: int, quiet: bool) -> None:
    """The ``qapcorr`` logger on stderr: warnings by default, INFO with -v, DEBUG with -vv."""
    import warnings

    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO)[min(verbose, 1)]
    if verbose >= 2:
        level = logging.DEBUG
    log = logging.getLogger("qapcorr")
    log.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("qapcorr: %(message)s"))
        log.addHandler(handler)
    if quiet:
        warnings.simplefilter("ignore")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _configure_logging(args.verbose, args.quiet)
    if getattr(args, "_run", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        code = int(args._run(args) or 0)
        # after Ctrl-C, or after the watchdog cancelled an overrunning HiGHS solve
        _exit_now_if_solver_still_running(code)
        return code
    except KeyboardInterrupt:
        # A solver stopped by Ctrl-C returns its incumbent (the command prints it and exits
        # 130 itself); this is an interrupt outside a solver's search: nothing to report.
        print("qapcorr: interrupted; no incumbent (stopped outside the solver's search)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print("qapcorr: error: out of memory (the problem is too large for this machine or "
              "solver)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, TypeError, FileNotFoundError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"qapcorr: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
