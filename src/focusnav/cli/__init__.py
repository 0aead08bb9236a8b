"""The ``focusnav`` command line: ``main(argv) -> int``.

Exit codes: 0 ok, 1 unsafe or fault found, 2 bad input. Errors go to stderr prefixed
with the program name, never as a traceback.

Each sub-command lives in its own module exposing ``register(subparsers)`` (which adds
its parser and sets ``func`` to a callable ``(args) -> int``).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from focusnav._util import FocusnavError

PROG = "focusnav"

# Sub-command modules, in the order ``focusnav --help`` lists them.
_COMMANDS: list[str] = [
    "sim",
    "scenarios",
    "render",
    "depth",
    "sweep",
    "reproduce",
    "barn",
    "rig",
    "replay",
    "live",
    "bench",
    "calibrate",
]


#: The arguments being parsed (for the hints of a parser's error).
_ARGV: list[str] = []


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        if "arguments are required" in message:
            # a misspelt required option (--ot for --out) is reported as missing: name the
            # closest option of what was typed
            hints = _hints([a for a in _ARGV if a.startswith("--")], self)
            if hints:
                message += f" ({'; '.join(hints)})"
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Obstacle avoidance by depth from focus.")
    from focusnav import __version__

    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _COMMANDS:
        importlib.import_module(f"focusnav.cli.{name}").register(sub)
    return parser


def error(message: str) -> int:
    """Print ``focusnav: error: message`` on stderr and return exit code 2."""
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def _hints(args: list[str], parser: argparse.ArgumentParser) -> list[str]:
    """``"--ot: did you mean --out?"`` for each of ``args`` that is no option of ``parser``
    but close to one."""
    import difflib

    options = [o for action in parser._actions for o in action.option_strings]
    hints = []
    for arg in args:
        name = arg.split("=", 1)[0]
        if name.startswith("--") and name not in options:
            close = difflib.get_close_matches(name, options, n=1, cutoff=0.8)
            if close:
                hints.append(f"{name}: did you mean {close[0]}?")
    return hints


def _unrecognised(extra: list[str], parser: argparse.ArgumentParser) -> str:
    """argparse's "unrecognized arguments" message, with the closest option of ``parser``."""
    hints = _hints(extra, parser)
    return f"unrecognized arguments: {' '.join(extra)}" + (
        f" ({'; '.join(hints)})" if hints else ""
    )


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _sigterm_as_interrupt() -> Any:
    """SIGTERM (``kill``, ``timeout``, systemd, Slurm) ends a command as Ctrl-C does: what
    finished is kept and the command says so (exit 130), instead of dying mid-write. ``sim``
    and ``live`` set their own handler for their loops. Returns the previous handler (None
    off the main thread, where Python cannot set one)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_interrupt)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    _ARGV[:] = list(sys.argv[1:] if argv is None else argv)
    try:
        args, extra = parser.parse_known_args(list(_ARGV))
        if extra:
            # the sub-command's usage, not the top level's, and the closest option
            subparsers = next(
                a for a in parser._actions if isinstance(a, argparse._SubParsersAction)
            )
            sub = subparsers.choices.get(getattr(args, "command", None) or "", parser)
            sub.error(_unrecognised(extra, sub))
    except SystemExit as exc:  # argparse: --help (0) or usage error (2)
        return int(exc.code or 0)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    previous = _sigterm_as_interrupt()
    try:
        return int(args.func(args))
    except FocusnavError as exc:
        return error(str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `focusnav rig --json | head`): not an error of ours.
        # Point stdout at devnull so the interpreter's final flush does not fail again.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
