"""Tests of toolkit.fit.spatio_temporal: FFD fit against EF_R over key frames, and the alternation with re-posing."""

import numpy as np
import pytest

from toolkit.body.skeleton import PARAM_NAMES, SEGMENT_NAMES
from toolkit.fit.blocks import POSE_BLOCKS
from toolkit.fit.shape_block import replace_shape
from toolkit.fit.spatio_temporal import FFD_ORDER, SpatioTemporalBudgets, fit_ffd, spatio_temporal_fit


def test_ffd_order_covers_every_segment_once_torso_first():
    flat = [s for g in FFD_ORDER for s in g]
    assert sorted(flat) == sorted(SEGMENT_NAMES)
    assert set(FFD_ORDER[0]) == {"pelvis", "abdomen", "thorax"}


def fat_thorax(scene):
    f = np.ones((16, 4, 4))
    f[SEGMENT_NAMES.index("thorax"), 2:4, :] = 1.25  # wider left and right
    return replace_shape(scene.shape, ffd=f)


def test_fit_ffd_recovers_a_wider_thorax_over_two_frames(scene):
    true = fat_thorax(scene)
    P = [scene.pose(), scene.pose(x=-0.1, yaw=-1.0)]
    E = [scene.energy(p, true) for p in P]
    xor0 = sum(e.xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=0).total for e, p in zip(E, P))
    shape, xor, n = fit_ffd(scene.model, scene.shape, P, E, level=0, order=[("thorax",)], max_evals=120)
    assert xor < 0.5 * xor0
    t = SEGMENT_NAMES.index("thorax")
    # The frontal (left/right) curves grew, most of the way to 1.25; others untouched.
    assert shape.ffd[t, 2:4].mean() > 1.12
    np.testing.assert_array_equal(np.delete(shape.ffd, t, axis=0), 1.0)
    with pytest.raises(ValueError, match="unknown segment 'tail'"):
        fit_ffd(scene.model, scene.shape, P, E, order=[("tail",)])


def test_spatio_temporal_fit_picks_diverse_key_frames_and_lowers_ef_r(scene):
    true = fat_thorax(scene)
    P = []
    for k in range(4):
        p = scene.pose()
        p[PARAM_NAMES.index("elbow_l_rx")] = [0.0, 0.05, 0.8, 1.2][k]
        P.append(p)
    E = [scene.energy(p, true) for p in P]
    seen = []
    small = SpatioTemporalBudgets(scale_evals=10, pose_evals=20, pose_sweeps=1)  # the inner fits' budgets
    r = spatio_temporal_fit(scene.model, scene.shape, np.array(P), E, k=2, level=0, max_evals=20, budgets=small,
                            progress=seen.append)
    # Farthest-point sampling over the joint angles: the two extremes of the elbow.
    assert sorted(r.key_frames.tolist()) == [0, 3]
    assert r.poses.shape == (2, 35)
    ef0 = sum(E[i].xor(scene.model.evaluate(scene.shape, P[i]).V, scene.model.faces, level=0).total for i in (0, 3))
    assert seen and seen[0].startswith("spatio-temporal FFD iteration 1: EF_R ")
    assert float(seen[-1].split("EF_R ")[1].split(" px")[0]) < ef0
    # Lazy energies and explicit key frames work the same way.
    r2 = spatio_temporal_fit(scene.model, scene.shape, np.array(P), lambda i: E[i], key_frames=[1], level=0, max_evals=2,
                             budgets=small)
    assert r2.key_frames.tolist() == [1]
    with pytest.raises(ValueError, match="key_frames must index"):
        spatio_temporal_fit(scene.model, scene.shape, np.array(P), E, key_frames=[7])
    with pytest.raises(ValueError, match=r"poses must have shape \(k, 35\)"):
        spatio_temporal_fit(scene.model, scene.shape, np.zeros((3, 4)), E)


def test_budgets_reach_the_inner_fits_and_default_to_theirs(scene):
    none = SpatioTemporalBudgets()
    assert none.given(max_evals="scale_evals", rounds="surface_rounds") == {}
    assert SpatioTemporalBudgets(pose_evals=7).given(max_evals="pose_evals", sweeps="pose_sweeps") == {"max_evals": 7}
    with pytest.raises(ValueError, match="offset_evals"):
        SpatioTemporalBudgets(offset_evals=0).given(max_evals="offset_evals")
    # the re-posing of one key frame with 1 evaluation per block and one sweep: no more
    # evaluations than the FFD's (16 segments x 1) plus one per pose block
    p = scene.pose()
    one = SpatioTemporalBudgets(scale_evals=1, pose_evals=1, pose_sweeps=1)
    r = spatio_temporal_fit(scene.model, scene.shape, p[None], [scene.energy(p)], key_frames=[0], level=0, max_evals=1,
                            refit_scales=False, budgets=one)
    assert r.n_evals <= 16 + len(POSE_BLOCKS)
