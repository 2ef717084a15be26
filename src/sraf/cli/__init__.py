"""The ``sraf`` command line: a thin layer over the library.

Each subcommand lives in its own module with ``register(subparsers)``; bad input
becomes one line on stderr and exit code 2, never a traceback.  SIGTERM becomes
:class:`Terminated` (so :func:`~sraf.files.atomic_write` removes its
temporary file) and exit code 143; running out of memory is one line and exit 2.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import re
import signal
import sys
import threading
import warnings
from contextlib import contextmanager

from ..errors import SrafError

__all__ = ["main", "UsageError", "ArgumentParser", "Terminated", "reported_warnings", "wrote"]

#: subcommand modules, in the order ``sraf --help`` lists them
COMMANDS = ("plan", "front", "mission", "compare", "demo", "simulate", "reproduce", "experiment", "view", "compile")


class UsageError(SrafError):
    """A command-line argument is wrong."""


class Terminated(BaseException):
    """The process got SIGTERM: unwinds like Ctrl-C, so that no temporary or partial file is left."""


def _rst_to_text(text: str) -> str:
    """Help text without reStructuredText markup: ``sraf plan`` and :func:`x` read as sraf plan and x."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return re.sub(r"``([^`]+)``", r"\1", text)


def wrote(path) -> None:
    """Say on stderr that an output file (or directory) was written: ``wrote FILE``, one line, for every output."""
    print(f"wrote {path}", file=sys.stderr, flush=True)


def _did_you_mean(word: str, options) -> str:
    """`` (did you mean --robots?)`` when ``word`` is close to one of ``options``, else ``""``."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (exit 2) instead of usage + error.

    Flags are never abbreviated (``--robot 5`` is not ``--robots 5``: ``allow_abbrev`` is off for
    every parser and subcommand); an unknown flag or choice gets a "did you mean" from the
    parser's own options.  Descriptions are often a module's docstring; ``--help`` shows them
    without RST markup.
    """

    def __init__(self, *args, **kwargs):
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message):  # noqa: D401 - argparse hook
        m = re.match(r"argument (\S+): invalid choice: '([^']*)'", message)  # (numbers are not quoted: no hint)
        if m:  # a mistyped subcommand or choice: the closest of the choices argparse lists
            action = next((a for a in self._actions if m.group(1) in (a.metavar, a.dest, *a.option_strings)), None)
            if action is not None and action.choices is not None:
                message += _did_you_mean(m.group(2), [str(c) for c in action.choices])
        sub = self.prog.removeprefix("sraf").strip()
        raise UsageError(f"{sub}: {message}" if sub else message)

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unknown flag is reported by the subcommand it was given to, with a "did you mean"."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self._subcommand_parser(ns) or self
            flags = [a.split("=", 1)[0] for a in extras if a.startswith("-") and len(a) > 1]
            hint = _did_you_mean(flags[0], parser._option_string_actions) if flags else ""
            parser.error(f"unrecognized arguments: {' '.join(extras)}{hint}")
        return ns

    def _subcommand_parser(self, ns):
        """The parser of the subcommand ``ns`` ran (None without subcommands)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(getattr(ns, action.dest, None))
        return None

    def format_help(self) -> str:
        return _rst_to_text(super().format_help())


@contextmanager
def reported_warnings():
    """Collect the warnings of the block and print each distinct one once on stderr after it.

    Rotation layers dropped for every candidate of a comparison would otherwise
    repeat the same line many times, or be hidden by Python's once-per-place filter.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    shown: list[str] = []
    for w in caught:
        msg = str(w.message).splitlines()[0] if str(w.message) else w.category.__name__
        if msg not in shown:
            shown.append(msg)
            print(f"sraf: warning: {msg}", file=sys.stderr)


def build_parser(command: str | None = None) -> ArgumentParser:
    """The ``sraf`` parser: every subcommand, or only ``command`` (what :func:`main` runs).

    Each subcommand's module is imported to register its flags; a run builds only the one it
    runs, so that ``sraf plan`` does not import the sweeps, the simulator or the pictures
    (start-up time, bench B11).
    """
    parser = ArgumentParser(
        prog="sraf",
        description="Survivability-optimal paths and formations for robot teams crossing threat maps "
        "(Shapira & Agmon 2015, and beyond).",
        epilog="`sraf COMMAND --help` for each command's flags.",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"sraf {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser, metavar="COMMAND")
    for name in (command,) if command in COMMANDS else COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _command_of(argv) -> str | None:
    """The subcommand ``argv`` runs, if it starts with one (``sraf --help``, a typo: None, all are built)."""
    args = sys.argv[1:] if argv is None else list(argv)
    return args[0] if args and args[0] in COMMANDS else None


def _terminate(signum, frame):
    raise Terminated


@contextmanager
def _sigterm_raises():
    """While the block runs, SIGTERM raises :class:`Terminated` (where a handler can be installed)."""
    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _compile_notice():
    """Say once per command that numba is compiling (seconds, first run of a kind of plan only).

    Always on stderr, a terminal or not: a log or a pipe waits those seconds too, and should
    know why.  Stdout keeps exactly the command's output.
    """
    from ..search.compiling import NOTICE

    said = []

    def notice() -> None:
        if not said:
            said.append(True)
            print(NOTICE, file=sys.stderr, flush=True)

    return notice


@contextmanager
def _sigint_noted(exiting: bool):
    """While the block runs, Ctrl-C raises KeyboardInterrupt as usual, and the list it yields remembers it.

    A library interrupted at the wrong moment may turn the KeyboardInterrupt into an error of its
    own (numpy interrupted while it loads raises ImportError): the CLI still reports an
    interruption.  A SIGINT handler that is not Python's default (ignored in a background job, an
    embedding program's own) is left alone.  ``exiting`` (the process's own command line, which
    exits next): Ctrl-C is ignored after the block, so that one during the interpreter's exit does
    not kill the process by signal after its outputs and exit code are settled.
    """
    noted: list[int] = []

    def handler(signum, frame):
        noted.append(signum)
        raise KeyboardInterrupt

    try:
        previous = signal.getsignal(signal.SIGINT)
        if previous is not signal.default_int_handler:
            previous = None
        else:
            signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        previous = None
    try:
        yield noted
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN if exiting else previous)


def main(argv=None) -> int:
    """Entry point of the ``sraf`` console script (``argv`` None: the process's own, and it exits next)."""
    with _sigint_noted(exiting=argv is None) as ctrl_c:
        code = _main(argv, ctrl_c)
    if argv is None and code == 130 and threading.active_count() > 1:
        # interrupted with a worker still running (a compiled phase that sees no signal, abandoned by
        # sraf.interrupt.in_worker): its outputs are settled and no file is open, so exit now rather than
        # wait seconds for the interpreter's shutdown to get past the worker
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    return code


def _compile_aside(argv) -> None:
    """A first ``sraf demo``: its search loop starts compiling in a second process before this one's imports."""
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] != "demo":
        return
    model = "continuous"  # the demo's default
    for i, a in enumerate(args):
        if a == "--model" and i + 1 < len(args):
            model = args[i + 1]
        elif a.startswith("--model="):
            model = a.split("=", 1)[1]
    from ..search import aside  # no numpy or numba: the second process starts at once

    aside.start(model)


def _main(argv, ctrl_c: list) -> int:
    compiling = previous_notice = None
    try:
        _compile_aside(argv)
        from ..search import compiling  # inside the try: a Ctrl-C while it loads is an interruption too

        previous_notice = compiling.set_notice(_compile_notice())
        with _sigterm_raises():
            args = build_parser(_command_of(argv)).parse_args(argv)
            return int(args.func(args) or 0)
    except SrafError as exc:
        print(f"sraf: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `sraf ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 0
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"sraf: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:
        detail = str(exc).splitlines()[0] if str(exc) else "the machine has too little memory for this run"
        print(f"sraf: error: out of memory: {detail}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sraf: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("sraf: terminated", file=sys.stderr)
        return 143
    except Exception:
        if not ctrl_c:
            raise
        print("sraf: interrupted", file=sys.stderr)  # a Ctrl-C that a library turned into its own error
        return 130
    finally:
        if compiling is not None:
            compiling.set_notice(previous_notice)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
