"""Tests of toolkit.fit.tracking: prediction, tracking in both directions, the final re-posing."""

import numpy as np
import pytest

from toolkit.body.skeleton import PARAM_BOUNDS, PARAM_NAMES
from toolkit.fit.tracking import PoseOptions, predict_pose, repose_frames, track_from, track_poses


def motion(scene, n=3):
    frames = []
    for k in range(n):
        p = scene.pose(x=0.2 + 0.03 * k)
        p[PARAM_NAMES.index("elbow_l_rx")] = 0.15 * k
        frames.append(p)
    return frames


@pytest.fixture(scope="module")
def walk(scene):
    poses = motion(scene)
    return poses, [scene.energy(p) for p in poses]


def test_predict_pose_constant_velocity_and_limits():
    a = np.zeros(35)
    b = np.zeros(35)
    b[0] = 0.1
    b[PARAM_NAMES.index("elbow_l_rx")] = 0.1
    p = predict_pose([a, b])
    assert p[0] == pytest.approx(0.2)
    assert p[PARAM_NAMES.index("elbow_l_rx")] == pytest.approx(0.2)
    # The elbow cannot hyperextend: 0 - 0.1 would be -0.1, clipped to the limit 0.
    q = predict_pose([b, a])
    assert q[PARAM_NAMES.index("elbow_l_rx")] == PARAM_BOUNDS[PARAM_NAMES.index("elbow_l_rx"), 0] == 0.0
    np.testing.assert_array_equal(predict_pose([b]), b)
    with pytest.raises(ValueError, match="at least one pose"):
        predict_pose([])
    with pytest.raises(ValueError, match=r"previous\[-1\] must have shape \(35,\)"):
        predict_pose([np.zeros(3)])


def test_track_poses_follows_a_motion(scene, walk):
    poses, energies = walk
    seen = []
    r = track_poses(scene.model, scene.shape, energies, poses[0], levels=[0], options=PoseOptions(max_evals=40),
                    progress=seen.append, rng=0)
    assert seen == [f"pose frame {i}: EF {x} px" for i, x in enumerate(r.xor_px)]
    assert r.poses.shape == (3, 35) and r.frames.tolist() == [0, 1, 2]
    for p, q in zip(r.poses, poses):
        assert np.linalg.norm(scene.joints(p) - scene.joints(q), axis=1).mean() < 0.02
    assert r.xor_px.shape == (3,) and r.retried.dtype == bool
    # Lazy energies need the frame indices.
    with pytest.raises(ValueError, match="frames is required"):
        track_poses(scene.model, scene.shape, lambda i: energies[i], poses[0])
    with pytest.raises(ValueError, match="one index per energy"):
        track_poses(scene.model, scene.shape, energies, poses[0], frames=[0, 1])


def test_track_from_runs_forward_then_backward_and_repose_keeps_the_order(scene, walk):
    poses, energies = walk
    lines = []
    opts = PoseOptions(max_evals=30, sweeps=1)
    r = track_from(scene.model, scene.shape, energies.__getitem__, poses[1], start_frame=1, span=(0, 3), levels=[0],
                   options=opts, rng=0, progress=lines.append)
    # Forward 1, 2, then backward 0 from frame 1's fit; rows sorted by frame.
    assert [l.split(":")[0] for l in lines] == ["pose frame 1", "pose frame 2", "pose frame 0"]
    assert r.frames.tolist() == [0, 1, 2] and r.poses.shape == (3, 35)
    for p, q in zip(r.poses, poses):
        assert np.linalg.norm(scene.joints(p) - scene.joints(q), axis=1).mean() < 0.02
    # The same as two track_poses calls with one generator.
    gen = np.random.default_rng(0)
    f = track_poses(scene.model, scene.shape, energies.__getitem__, poses[1], frames=[1, 2], levels=[0], options=opts,
                    rng=gen)
    b = track_poses(scene.model, scene.shape, energies.__getitem__, f.poses[0], frames=[0], levels=[0], options=opts,
                    rng=gen)
    np.testing.assert_array_equal(r.poses, np.concatenate([b.poses, f.poses]))
    lines.clear()
    first = dict(zip(r.frames.tolist(), r.poses))
    fin = repose_frames(scene.model, scene.shape, energies.__getitem__, first, frames=[0, 1, 2], levels=[0],
                        options=opts, rng=0, progress=lines.append)
    assert fin.frames.tolist() == [0, 1, 2] and not fin.retried.any()
    assert [l.split(":")[0] for l in lines] == [f"final pose frame {i}" for i in range(3)]
    # Each frame starts from the better of its tracked pose and the prediction: no worse
    # (within the pixel or two by which the partial rendering of a block may differ).
    assert np.all(fin.xor_px <= r.xor_px + 3)
    with pytest.raises(ValueError, match="levels must not be empty"):
        repose_frames(scene.model, scene.shape, energies.__getitem__, first, frames=[0], levels=[])
