"""The typed toolkit package (it ships ``py.typed``) passes mypy with the project's config.

The config is ``[tool.mypy]`` in ``pyproject.toml``: lenient (no strict mode, untyped
third-party packages are Any); every module of toolkit is checked, toolkit/fit included.
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow  # mypy over toolkit takes a minute without its cache: scheduled first (tests/conftest.py)


def test_toolkit_passes_mypy():
    pytest.importorskip("mypy", reason="mypy is in the test extra: pip install -e '.[test]'")
    # the cache (.mypy_cache, git-ignored) makes every run after the first a few seconds
    res = subprocess.run([sys.executable, "-m", "mypy", "toolkit"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
