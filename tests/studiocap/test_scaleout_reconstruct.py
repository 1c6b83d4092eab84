"""``reconstruct_take`` on a Dask LocalCluster (``studiocap reconstruct --workers N``):
the silhouettes and the refinement as per-frame tasks give the serial run's output, and
the progress lines count the run's tasks in one total.

The session is tiny (4 cameras at 64 px, a coarse model, few evaluations): the point is
the wiring, not the fit's accuracy.
"""

from __future__ import annotations

import json
import re
import socket
import warnings

import numpy as np
import pytest

from studiocap.reconstruct import FitConfig, reconstruct_take
from studiocap.scaleout import open_runner, read_frame_silhouettes
from studiocap.simulate.session import simulate_session
from toolkit.mesh import read_mesh

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

TINY = FitConfig(resolution=12, fit_px=64, coarse_levels=1, n_init_frames=1, skeleton_iterations=1, k=2,
                 stc_iterations=1, pose_evals=15, ffd_evals=10, final_sweeps=1, skeleton_evals=30)
N = 3


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("scaleout_reconstruct")
    simulate_session(root / "sim", actor="template", n_frames=N, size=(64, 64), n_cameras=4, init_frames=1,
                     calibration_frames=0, hidden_cameras=0, resolution=12, seed=4)
    take = root / "sim" / "take"
    serial = reconstruct_take(take, root / "serial", config=TINY, keypoints=False)
    lines: list[str] = []
    with open_runner(workers=2) as runner:
        dask = reconstruct_take(take, root / "dask", config=TINY, keypoints=False, runner=runner, progress=lines.append)
    return root, serial, dask, lines


def test_workers_give_the_serial_output(runs):
    root, serial, dask, _ = runs
    assert dask.frames == serial.frames == list(range(N))
    assert (root / "dask" / "poses.json").read_bytes() == (root / "serial" / "poses.json").read_bytes()
    assert (root / "dask" / "body.json").read_bytes() == (root / "serial" / "body.json").read_bytes()
    for f in range(N):
        for sub in ("meshes_stc", "meshes"):
            a = read_mesh(root / "dask" / sub / f"{f:06d}.ply").V
            b = read_mesh(root / "serial" / sub / f"{f:06d}.ply").V
            assert np.abs(a - b).max() <= 1e-9
    assert json.loads((root / "dask" / "report.json").read_text())["workers"] == 2


def test_silhouettes_were_tasks_kept_in_the_output(runs):
    root = runs[0]
    for f in range(N):
        kept = read_frame_silhouettes(root / "dask", f)
        assert kept is not None and len(kept[0]) == 4


def test_progress_counts_the_whole_run(runs):
    lines = runs[3]
    counts = [tuple(map(int, m.groups())) for m in (re.search(r"(\d+)/(\d+) tasks of the run", x) for x in lines) if m]
    # N silhouette tasks, then N refinement tasks, counted against one total
    assert [c[0] for c in counts] == list(range(1, 2 * N + 1))
    assert {c[1] for c in counts} == {2 * N}


def test_no_dashboard_port_warning():
    s = socket.socket()
    try:
        s.bind(("127.0.0.1", 8787))
        s.listen()
    except OSError:
        pass  # something holds 8787 already: the same situation
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with open_runner(workers=1) as runner:
                assert runner.workers == 1
    finally:
        s.close()
    assert not [w for w in caught if "8787" in str(w.message)]
