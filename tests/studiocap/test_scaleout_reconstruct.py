"""``reconstruct_take`` on a Dask LocalCluster (``studiocap reconstruct --workers N``):
the silhouettes and the refinement as per-frame tasks give the serial run's output, and
the progress lines count the run's tasks in one total.

The session is tiny (4 cameras at 64 px, a coarse model, few evaluations): the point is
the wiring, not the fit's accuracy. Both runs are those of examples/scaleout_reconstruct.py
(``--workers 2 --frames 3``), made once for the suite (``scaleout_example_run`` in
tests/conftest.py) and also read by the example's test; that run started its cluster while
port 8787 was held.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from studiocap.scaleout import read_frame_silhouettes
from toolkit.mesh import read_mesh

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

N = 3


@pytest.fixture(scope="module")
def runs(scaleout_example_run):
    """The example's run (tests/conftest.py): the same tiny session (seed 4, N frames)
    reconstructed serially into ``serial/`` and on a two-worker LocalCluster into
    ``tasks/`` with one small FitConfig; its progress lines of the tasks as printed."""
    root, rc, out = scaleout_example_run
    assert rc == 0
    return root, [line.strip() for line in out.splitlines() if "tasks of the run" in line]


def test_workers_give_the_serial_output(runs):
    root, _ = runs
    frames = [[f["frame"] for f in json.loads((root / d / "poses.json").read_text())["frames"]] for d in ("tasks", "serial")]
    assert frames[0] == frames[1] == list(range(N))
    assert (root / "tasks" / "poses.json").read_bytes() == (root / "serial" / "poses.json").read_bytes()
    assert (root / "tasks" / "body.json").read_bytes() == (root / "serial" / "body.json").read_bytes()
    for f in range(N):
        for sub in ("meshes_stc", "meshes"):
            a = read_mesh(root / "tasks" / sub / f"{f:06d}.ply").V
            b = read_mesh(root / "serial" / sub / f"{f:06d}.ply").V
            assert np.abs(a - b).max() <= 1e-9
    assert json.loads((root / "tasks" / "report.json").read_text())["workers"] == 2


def test_silhouettes_were_tasks_kept_in_the_output(runs):
    root = runs[0]
    for f in range(N):
        kept = read_frame_silhouettes(root / "tasks", f)
        assert kept is not None and len(kept[0]) == 4


def test_progress_counts_the_whole_run(runs):
    lines = runs[1]
    counts = [tuple(map(int, m.groups())) for m in (re.search(r"(\d+)/(\d+) tasks of the run", x) for x in lines) if m]
    # N silhouette tasks, then N refinement tasks, counted against one total
    assert [c[0] for c in counts] == list(range(1, 2 * N + 1))
    assert {c[1] for c in counts} == {2 * N}


def test_no_dashboard_port_warning(scaleout_example_run):
    # the example's open_runner(workers=2) started while 8787 (Dask's default dashboard
    # port) was held (tests/conftest.py): no warning about the port
    messages = json.loads((scaleout_example_run[0] / "warnings.json").read_text())
    assert not [m for m in messages if "8787" in m]
