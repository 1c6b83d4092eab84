"""Tests of examples/scaleout_reconstruct.py (a tiny session, the tasks on a two-worker
LocalCluster). The run is made once for the suite (``scaleout_example_run`` in
tests/conftest.py) and tests/studiocap/test_scaleout_reconstruct.py checks its outputs."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)


def test_reconstruct_as_tasks_example(scaleout_example_run):
    root, rc, out = scaleout_example_run
    assert rc == 0
    # 3 silhouette tasks and 3 refinement tasks, counted in one total
    assert "6/6 tasks of the run" in out and "the same" in out
    assert (root / "serial" / "poses.json").is_file() and (root / "tasks" / "poses.json").is_file()
