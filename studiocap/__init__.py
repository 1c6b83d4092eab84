"""studiocap: the application (command line, pipeline over a take, simulated studio, demo, report)."""

from importlib.metadata import PackageNotFoundError, version

try:  # the one version string is the distribution's, in pyproject.toml
    __version__ = version("studiocap")
except PackageNotFoundError:  # pragma: no cover - running from a tree that was never installed
    __version__ = "0+unknown"
