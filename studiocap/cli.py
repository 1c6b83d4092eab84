"""The ``studiocap`` console script.

Every subcommand lives in its own module of :mod:`studiocap.commands` with two
functions: ``add_parser(subparsers)`` and ``run(args) -> int``. A user's mistake
(a ``ValueError`` or ``OSError``: a bad file, a missing camera, a wrong option) is
printed as one line naming the file and the problem, with exit status 2
(:func:`toolkit.fileio.explain_os_error`: a file where an output folder must be is said
as such, not as errno's text); a warning is one line too; a traceback means a bug in
studiocap.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import Any

__all__ = ["main", "COMMANDS"]

#: The fixed commands of docs/FORMATS.md, in the order ``--help`` lists them.
COMMANDS = ("demo", "simulate", "calibrate", "record", "ingest", "reconstruct", "keypoints", "evaluate", "render", "rig", "export", "view")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="studiocap",
        description="Human shape and motion from synchronized multi-view studio video.",
    )
    parser.add_argument("--version", action="version", version=f"studiocap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        mod = importlib.import_module(f"studiocap.commands.{name}")
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    previous = None
    try:
        previous = _terminate_as_interrupt()
        parser = build_parser()  # imports every command: a Ctrl-C may come in the middle
        args = parser.parse_args(_joined_ranges(sys.argv[1:] if argv is None else argv))
    except KeyboardInterrupt:
        _restore_terminate(previous)
        print("studiocap: interrupted before the command started; nothing was written", file=sys.stderr)
        _ending()
        return 130
    previous = _end_of_loading(previous)
    try:
        with warnings.catch_warnings():  # restores Python's display afterwards
            warnings.showwarning = _one_line_warning(args.command)
            return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print(f"studiocap {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        from toolkit.fileio import explain_os_error

        msg = explain_os_error(exc) if isinstance(exc, OSError) else " ".join(str(exc).split()) or type(exc).__name__
        print(f"studiocap {args.command}: error: {msg}", file=sys.stderr)
        return 2
    finally:
        _restore_terminate(previous)
        _ending()


#: The options whose value is a frame range ``A:B``.
RANGE_OPTIONS = ("--frames", "--init-frames", "--fit-frames", "--check-frames")


def _joined_ranges(argv: Sequence[str]) -> list[str]:
    """``--frames -1:2`` as ``--frames=-1:2``: argparse takes a value that starts with a dash
    and is no plain negative number for an option and says "expected one argument"; joined,
    the range's own check says what is wrong with it."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in RANGE_OPTIONS and token.startswith("-") and ":" in token:
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _one_line_warning(command: str) -> Any:
    """A ``warnings.showwarning`` printing ``studiocap COMMAND: warning: MESSAGE`` on one
    line (the library's warnings name the file; Python's own display adds its source line)."""

    def show(message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None) -> None:
        print(f"studiocap {command}: warning: {' '.join(str(message).split())}", file=sys.stderr if file is None else file)

    return show


def _ending() -> None:
    """The command line's process ends (its status is decided): a second Ctrl-C while
    Python exits must not turn it into a traceback or a death by SIGINT. Only for the
    ``studiocap`` console script and ``python -m studiocap``, in the main thread."""
    import signal
    import threading

    from . import _started_as_command

    if _started_as_command() and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _end_of_loading(previous: Any) -> Any:
    """From here on SIGINT (and SIGTERM, :func:`_terminate_as_interrupt`) is Python's
    KeyboardInterrupt again, which every command handles (what it finished is kept and
    said): undo the loading-time handler that ``studiocap/__init__.py`` installs for the
    command line. Returns the SIGTERM handler to restore at the end."""
    import signal

    from . import _interrupted_while_loading

    if signal.getsignal(signal.SIGINT) is _interrupted_while_loading:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGTERM) is _interrupted_while_loading:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        previous = _terminate_as_interrupt()
    return previous


def _restore_terminate(previous: Any) -> None:
    if previous is not None:
        import signal

        signal.signal(signal.SIGTERM, previous)


def _terminate_as_interrupt() -> Any:
    """SIGTERM ends a command as Ctrl-C does (KeyboardInterrupt): what it finished is
    kept and said, and the output stays resumable. Only in the main thread, and only
    where nobody else handles SIGTERM; returns the handler to restore (None: untouched)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGTERM)
    if previous not in (signal.SIG_DFL, None):
        return None

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    return previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
