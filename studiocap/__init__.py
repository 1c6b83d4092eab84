"""studiocap: the application (command line, pipeline over a take, simulated studio, demo, report)."""

import sys


def _interrupted_while_loading(signum, frame):  # noqa: ANN001 - a signal handler
    """Ctrl-C or SIGTERM while Python loads studiocap for the command line: one line, exit 130."""
    import os

    os.write(2, b"studiocap: interrupted before the command started; nothing was written\n")
    os._exit(130)


def _started_as_command() -> bool:
    """Whether this process is the ``studiocap`` console script or ``python -m studiocap``."""
    orig = getattr(sys, "orig_argv", [])
    name = sys.argv[0].replace("\\", "/").rsplit("/", 1)[-1] if sys.argv else ""
    return name.removesuffix(".exe") == "studiocap" or any(
        a == "-m" and b == "studiocap" for a, b in zip(orig, orig[1:])) or "-mstudiocap" in orig


# The command line's first act: a Ctrl-C or SIGTERM during the second or so of imports
# that follow (studiocap.cli imports every command) ends with one line instead of a
# traceback (and never as a KeyboardInterrupt raised inside an extension's import, which
# can make Python end by SIGINT after the message). _signal is the builtin that ``signal``
# wraps (no import cost). Only for the command line, only in the main thread, and only
# where the signal has its default handler (never for a program that imports
# studiocap); studiocap.cli.main puts the command's handlers (KeyboardInterrupt) in place
# before the command runs, so commands end cleanly and say what they kept.
if _started_as_command():
    import _signal

    for _num, _default in ((_signal.SIGINT, _signal.default_int_handler), (_signal.SIGTERM, _signal.SIG_DFL)):
        if _signal.getsignal(_num) is _default:
            try:
                _signal.signal(_num, _interrupted_while_loading)
            except ValueError:  # not the main thread
                break

from importlib.metadata import PackageNotFoundError, version  # noqa: E402 - after the handler

try:  # the one version string is the distribution's, in pyproject.toml
    __version__ = version("studiocap")
except PackageNotFoundError:  # pragma: no cover - running from a tree that was never installed
    __version__ = "0+unknown"
