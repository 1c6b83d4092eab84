"""Tests of the per-frame stages as tasks: silhouettes, chunked tracking (studiocap.chunks),
rendering and keypoints (studiocap.scaleout), serially and on one Dask LocalCluster.

A tiny simulated session (4 cameras at 64 px, a coarse actor); the true shape and the
true pose of the first frame stand in for the fitted ones: the point is the machinery
(the same result in this process and on workers, chains and keypoint starts, the
stitching), not the tracking's accuracy (``bench/bench_scaleout.py --tracking``).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from studiocap.chunks import KeptSilhouetteEnergy, silhouette_frames, track_chunked
from studiocap.scaleout import keypoint_frames, open_runner, read_frame_silhouettes, render_frames
from studiocap.simulate.session import simulate_session
from toolkit.body.model import read_body_json, read_poses_json
from toolkit.fit.tracking import PoseOptions

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

N = 6


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    root = tmp_path_factory.mktemp("chunks")
    simulate_session(root / "sim", actor="template", n_frames=N, size=(64, 64), n_cameras=4, init_frames=1,
                     calibration_frames=0, hidden_cameras=0, resolution=12, seed=3)
    model, shape = read_body_json(root / "sim" / "truth" / "body.json")
    doc = read_poses_json(root / "sim" / "truth" / "poses.json")
    poses = {int(fr["frame"]): np.asarray(fr["values"], dtype=float) for fr in doc["frames"]}
    out = root / "out"
    silhouette_frames(root / "sim" / "take", out, range(N))
    return root, model, shape, poses, out


@pytest.fixture(scope="module")
def runner():
    with open_runner(workers=2) as r:
        yield r


def _track(sim, runner=None, start_pose_of=None):
    root, model, shape, poses, out = sim
    energy = KeptSilhouetteEnergy(str(root / "sim" / "take"), str(out), 2)
    return track_chunked(energy, model.resolution, shape, poses[0], start_frame=0, span=(0, N), length=3, overlap=2,
                         levels=[0], options=PoseOptions(max_evals=10, sweeps=1), runner=runner,
                         start_pose_of=start_pose_of)


@pytest.fixture(scope="module")
def chain(sim):
    """The chain of two chunks tracked in this process (read by the tests, never changed)."""
    return _track(sim)


def test_silhouettes_are_kept_per_frame(sim):
    root, _, _, _, out = sim
    names, masks = read_frame_silhouettes(out, 2)
    assert len(names) == 4 and masks[0].shape == (64, 64) and masks[0].any()
    assert silhouette_frames(root / "sim" / "take", out, range(N), resume=True) == []


def test_chain_of_chunks_in_process_and_on_two_workers(sim, runner, chain):
    serial = chain
    assert serial.track.frames.tolist() == list(range(N))
    assert [r.started_from for r in serial.chunks] == ["given", "previous chunk"]
    assert len(serial.stitched.overlaps) == 1 and serial.overlap_report()[0]["frames"] == [3, 4]
    lines = []
    dask = track_chunked(*_args(sim), **_kw(sim), runner=runner, progress=lines.append)
    np.testing.assert_array_equal(dask.track.poses, serial.track.poses)
    assert len(lines) == 2 and "chunk" in lines[0]


def test_a_chain_of_chunks_continues_the_serial_track(sim, chain):
    from toolkit.fit.tracking import track_from

    root, model, shape, poses, out = sim
    energy = KeptSilhouetteEnergy(str(root / "sim" / "take"), str(out), 2)
    ser = track_from(model, shape, energy, poses[0], start_frame=0, span=(0, N), levels=[0],
                     options=PoseOptions(max_evals=10, sweeps=1), rng=0)
    # a retried frame draws random restarts (another generator per chunk): compare up to the first
    retried = ser.retried.copy()
    for r in chain.chunks:
        retried[r.track.frames[r.track.retried]] = True
    first = int(np.argmax(retried)) if retried.any() else N
    assert first > 3  # into the second chunk, which starts at frame 3 from the first one's track
    np.testing.assert_array_equal(chain.track.poses[:first], ser.poses[:first])
    # the second chunk's own track (not only the stitched one) is the serial one
    own = chain.chunks[1].track
    k = own.frames < first
    np.testing.assert_array_equal(own.poses[k], ser.poses[own.frames[k]])
    restarted = track_chunked(*_args(sim), **_kw(sim), continue_track=False)
    assert restarted.chunks[1].track.frames.tolist() == own.frames.tolist()


def _args(sim):
    root, model, shape, poses, out = sim
    return KeptSilhouetteEnergy(str(root / "sim" / "take"), str(out), 2), model.resolution, shape, poses[0]


def _kw(sim):
    return dict(start_frame=0, span=(0, N), length=3, overlap=2, levels=[0],
                options=PoseOptions(max_evals=10, sweeps=1))


def test_keypoint_starts_make_chunks_independent(sim):
    _, _, _, poses, _ = sim
    res = _track(sim, start_pose_of=lambda f: poses[f])
    assert [r.started_from for r in res.chunks] == ["given", "keypoints"]
    d = res.overlap_report()[0]["switch_disagreement_m"]
    assert 0.0 <= d < 0.05


def test_render_per_frame_tasks_match_the_serial_renders(sim, runner):
    root, _, _, _, _ = sim
    out = root / "render_out"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(root / "sim" / "truth" / "meshes", out / "meshes")
    take, views = root / "sim" / "take", root / "sim" / "take" / "rig.toml"
    assert render_frames(out, take, views, out / "serial", frames=[0, 1]) == [0, 1]
    assert render_frames(out, take, views, out / "dask", frames=[0, 1], runner=runner) == [0, 1]
    pngs = sorted(p.relative_to(out / "serial") for p in (out / "serial").rglob("*.png"))
    assert len(pngs) == 8 and (out / "dask" / "c0.mp4").is_file()
    for p in pngs:
        assert (out / "serial" / p).read_bytes() == (out / "dask" / p).read_bytes()
    assert render_frames(out, take, views, out / "dask", frames=[0, 1], resume=True, video=False) == []


def test_keypoints_per_frame_tasks(sim, runner, tmp_path):
    from ingest.keypoints.mediapipe_pose import mediapipe_available

    if not mediapipe_available():
        pytest.skip("mediapipe is not installed (the keypoints extra)")
    root = sim[0]
    assert keypoint_frames(root / "sim" / "take", tmp_path / "kp", [0, 1], runner=runner) == [0, 1]
    assert len(list((tmp_path / "kp").rglob("*.json"))) >= 8  # one per camera and frame (+ names.json)


def test_reconstruct_keypoints_as_tasks_equal_the_serial_detection(sim, runner, tmp_path):
    """``reconstruct --workers``: MediaPipe as one task per frame writes the keypoints a
    detector in this process writes (both in single-image mode)."""
    from ingest.keypoints.mediapipe_pose import mediapipe_available
    from ingest.take import Take
    from studiocap.take_keypoints import open_keypoint_source

    if not mediapipe_available():
        pytest.skip("mediapipe is not installed (the keypoints extra)")
    tk = Take.open(sim[0] / "sim" / "take")
    a = open_keypoint_source(tk, "auto", tmp_path / "serial", frames=[0, 1])
    b = open_keypoint_source(tk, "auto", tmp_path / "dask", frames=[0, 1], runner=runner)
    assert "task per frame" in b.description and "task" not in a.description
    files = sorted(p.relative_to(tmp_path / "serial") for p in (tmp_path / "serial" / "keypoints2d").rglob("*.json"))
    assert len(files) >= 8
    for rel in files:
        assert (tmp_path / "dask" / rel).read_bytes() == (tmp_path / "serial" / rel).read_bytes(), rel


def test_chunks_re_initialize_a_doubted_frame_from_its_keypoints(sim, runner):
    """``reinit`` and ``doubt`` reach the chunks' tracking (as the pipeline's serial
    tracking uses them): a frame whose pose is doubted is refitted from its own pose,
    in this process and on the workers alike (the callables pickled to them)."""
    _, _, _, poses, _ = sim
    true = {f: p.copy() for f, p in poses.items()}
    kw = dict(_kw(sim), reinit=lambda f: true[f], doubt=lambda f, pose: f == 4)
    serial = track_chunked(*_args(sim), **kw)
    assert serial.track.retried[4] and serial.track.reinitialized[4]
    assert not serial.track.reinitialized[[0, 1, 2, 3, 5]].any()
    dask = track_chunked(*_args(sim), **kw, runner=runner)
    np.testing.assert_array_equal(dask.track.poses, serial.track.poses)
    np.testing.assert_array_equal(dask.track.reinitialized, serial.track.reinitialized)
