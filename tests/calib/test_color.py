"""Colour transforms: exact recovery, outliers, unlinked cameras, sampling rendered patches."""

from __future__ import annotations

import numpy as np
import pytest

from calib.boards import INK_RGB, PAPER_RGB, Board, ColorChart
from calib.color import (
    estimate_color_transforms,
    pair_color_difference,
    sample_board_colors,
)
from studiocap.simulate.rig import color_responses, invert_color_response
from toolkit.camera import Rig, look_at

I34 = np.hstack([np.eye(3), np.zeros((3, 1))])


def observe(true_rgb, responses, seen):
    """values[c, k] = response_c(true_rgb[k]) where seen[c, k], else NaN."""
    V = np.einsum("cij,kj->cki", responses[:, :, :3], true_rgb) + responses[:, None, :, 3]
    V[~seen] = np.nan
    return V


def expected_map(A_ref, A_c):
    inv = invert_color_response(A_c)
    return np.hstack([A_ref[:, :3] @ inv[:, :3], (A_ref[:, :3] @ inv[:, 3] + A_ref[:, 3])[:, None]])


def test_pair_difference_hand_worked():
    V = np.array([[[0.0, 0, 0], [1, 1, 1]], [[3.0, 4, 0], [np.nan, np.nan, np.nan]]])
    assert pair_color_difference(V) == 5.0
    A = np.stack([I34, np.hstack([np.eye(3), [[-3.0], [-4.0], [0.0]]])])
    assert pair_color_difference(V, A) == 0.0


def test_exact_recovery_through_a_chain():
    rng = np.random.default_rng(0)
    A = color_responses(4, rng=1)
    true = rng.uniform(30, 220, (400, 3))
    seen = np.zeros((4, 400), bool)
    for c in range(4):  # camera c sees blocks c and c + 1: a chain 0-1-2-3, 3 never with 0
        seen[c, c * 100 : (c + 2) * 100] = True
    r = estimate_color_transforms(observe(true, A, seen), reference=0)
    assert r.linked.all() and r.after < 1e-6 and r.before > 5 and r.reduction > 0.999
    np.testing.assert_allclose(r.transforms[0], I34)
    for c in range(1, 4):
        np.testing.assert_allclose(r.transforms[c], expected_map(A[0], A[c]), atol=1e-6)


def test_outliers_are_rejected():
    rng = np.random.default_rng(1)
    A = color_responses(3, rng=2)
    true = rng.uniform(30, 220, (300, 3))
    V = observe(true, A, np.ones((3, 300), bool))
    V[1, :20] = rng.uniform(0, 255, (20, 3))  # mismatched samples (e.g. a highlight)
    r = estimate_color_transforms(V)
    np.testing.assert_allclose(r.transforms[1], expected_map(A[0], A[1]), atol=1e-6)
    assert r.inlier_fraction == pytest.approx(1 - 40 / 900)  # the 20 bad samples spoil 2 pairs each


def test_unlinked_camera_keeps_identity():
    rng = np.random.default_rng(2)
    A = color_responses(3, rng=3)
    true = rng.uniform(30, 220, (200, 3))
    seen = np.zeros((3, 200), bool)
    seen[:2, :100] = True
    seen[2, 100:] = True
    r = estimate_color_transforms(observe(true, A, seen))
    assert r.linked.tolist() == [True, True, False]
    np.testing.assert_allclose(r.transforms[2], I34)


def test_bad_input():
    with pytest.raises(ValueError, match=r"values must have shape \(n_cameras, k, 3\)"):
        estimate_color_transforms(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="reference must be <= 1"):
        estimate_color_transforms(np.zeros((2, 5, 3)), reference=2)
    r = estimate_color_transforms(np.full((2, 0, 3), np.nan))  # nothing shared: identity
    assert r.n_pairs == 0 and np.allclose(r.transforms, I34)


def test_sampling_rendered_board_gives_its_albedo():
    from studiocap.simulate.boards import _texture_pyramid, render_board_view

    board = Board("charuco", 5, 4, 0.1, 0.075, "DICT_4X4_50",
                  chart=ColorChart(origin_m=(0.0, 0.43), patch_m=0.07, gap_m=0.012, columns=6, rows=4))
    cam = look_at("c0", [0.25, 0.4, -1.3], [0.25, 0.4, 0.0], size=(320, 320), focal_px=300.0, up=(0, -1, 0))
    T = np.eye(4)  # the board plane z = 0, printed side towards the camera at z < 0
    tex = _texture_pyramid(board, 40)
    img, front, _ = render_board_view(cam, T, tex, np.full((320, 320, 3), 100, np.float32))
    assert front
    img = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    s = sample_board_colors(Rig((cam,)), board, {0: T}, lambda c, f: img, workers=1)

    nb, nw = (len(x) for x in board.square_centres())
    ok = np.isfinite(s.values[0, :, 0])
    assert ok[:nb].all() and ok[nb + nw :].all()  # black squares and chart patches in view
    np.testing.assert_allclose(s.values[0, :nb], INK_RGB, atol=1.0)
    chart = INK_RGB + (PAPER_RGB - INK_RGB) * board.chart.colors / 255.0
    np.testing.assert_allclose(s.values[0, nb + nw :], chart, atol=1.5)
    w = s.values[0, nb : nb + nw][ok[nb : nb + nw]]
    np.testing.assert_allclose(w, PAPER_RGB, atol=2.0)
