"""Tests of studiocap.scaleout: per-frame refinement tasks on a real Dask LocalCluster.

The session is tiny (4 cameras at 64 px, a coarse actor): the point is the machinery
(same results serially and on workers, a killed worker's task rerun, resume), not the
refinement's accuracy, which tests/toolkit/refine covers.
"""

from __future__ import annotations

import os
import shutil
import threading
import time

import numpy as np
import pytest

from studiocap.scaleout import SerialRunner, open_runner, refine_frames
from studiocap.simulate.session import simulate_session
from toolkit.mesh import read_mesh

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

FRAMES = [0, 1, 2]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("scaleout")
    simulate_session(root / "sim", actor="template", n_frames=len(FRAMES), size=(64, 64), n_cameras=4, init_frames=1,
                     calibration_frames=0, hidden_cameras=0, resolution=12, seed=2)
    return root


def _output(root, name):
    out = root / name
    shutil.rmtree(out, ignore_errors=True)
    # the true surface without its detail stands in for the silhouette fit
    shutil.copytree(root / "sim" / "truth" / "meshes_nodetail", out / "meshes_stc")
    return out


@pytest.fixture(scope="module")
def runner():
    """One real two-worker LocalCluster for the module's two runs on workers (one start-up,
    7 s of CPU, fewer): the run with a killed worker comes second, and the cluster's nanny
    restarts the worker it lost as it would for a user's run."""
    with open_runner(workers=2) as r:
        yield r


@pytest.fixture(scope="module")
def serial(session):
    out = _output(session, "serial")
    return out, refine_frames(session / "sim" / "take", out, FRAMES)


def test_serial_run_writes_every_mesh(serial):
    out, res = serial
    assert res.computed == FRAMES
    assert sorted(p.name for p in (out / "meshes").glob("*.ply")) == ["000000.ply", "000001.ply", "000002.ply"]
    assert np.abs(res.raw_displacement).max() > 0  # the refinement did move vertices


def test_two_workers_give_the_serial_result(session, serial, runner):
    out_s, res_s = serial
    out = _output(session, "dask")
    assert runner.workers == 2
    res = refine_frames(session / "sim" / "take", out, FRAMES, runner=runner)
    np.testing.assert_array_equal(res.displacement, res_s.displacement)
    for f in FRAMES:
        a = read_mesh(out / "meshes" / f"{f:06d}.ply").V
        b = read_mesh(out_s / "meshes" / f"{f:06d}.ply").V
        assert np.abs(a - b).max() <= 1e-9


def test_a_killed_worker_loses_nothing(session, serial, runner):
    _, res_s = serial
    out = _output(session, "killed")
    work = out / ".work" / "refine"
    killed = []
    client = runner.client

    def kill_one():
        # once the first frame is on disk, kill a worker that is busy with another
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not (work.is_dir() and any(work.iterdir())):
            time.sleep(0.05)
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            killed.append(busy[0])
            try:
                client.run(os._exit, 1, workers=[busy[0]], wait=False)
            except Exception:  # the worker may die before it answers
                pass

    t = threading.Thread(target=kill_one, daemon=True)
    t.start()
    res = refine_frames(session / "sim" / "take", out, FRAMES, runner=runner)
    t.join(timeout=60)
    assert killed, "no worker was busy to be killed"
    np.testing.assert_array_equal(res.displacement, res_s.displacement)


def test_resume_skips_finished_frames(session, serial):
    out_s, res_s = serial
    out = _output(session, "resume")
    shutil.copytree(out_s / ".work", out / ".work")
    os.remove(out / ".work" / "refine" / "000001.npz")
    (out / ".work" / "refine" / "000002.npz").write_bytes(b"half a file")  # a damaged one is redone
    res = refine_frames(session / "sim" / "take", out, FRAMES, resume=True, runner=SerialRunner())
    assert res.computed == [1, 2]
    np.testing.assert_array_equal(res.displacement, res_s.displacement)


def test_bad_arguments(session, tmp_path):
    with pytest.raises(ValueError, match="not both"):
        with open_runner(workers=2, scheduler="tcp://127.0.0.1:1"):
            pass
    with pytest.raises(ValueError, match="no frames"):
        refine_frames(session / "sim" / "take", tmp_path, [])
