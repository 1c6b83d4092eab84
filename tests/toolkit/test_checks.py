"""Tests of the shared input checkers themselves: every accepting and every error path."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.checks import (
    check_array,
    check_choice,
    check_faces,
    check_fps,
    check_image,
    check_image_mask,
    check_int,
    check_mesh,
    check_nonnegative,
    check_points,
    check_positive,
    check_rng,
    check_vertex_mask,
    check_vertex_values,
    check_vertices,
)

# -- check_array ----------------------------------------------------------------------


def test_check_array_converts_and_copies():
    src = np.array([[1, 2, 3]], dtype=np.int32)
    out = check_array(src, name="x", shape=(None, 3))
    assert out.dtype == np.float64 and out.shape == (1, 3)
    out[0, 0] = 99
    assert src[0, 0] == 1  # a copy, never a view of the input
    f = np.ones(3)
    assert check_array(f, name="f") is not f
    np.testing.assert_array_equal(check_array([True, False], name="b"), [1.0, 0.0])
    assert check_array([1.0, 2.0], name="i", dtype=np.int64).dtype == np.int64
    assert check_array(3.5, name="s", shape=()).shape == ()


@pytest.mark.parametrize(
    "x, kw, exc, match",
    [
        (None, {}, TypeError, "x must be an array, got None"),
        ([[1, 2], [3]], {}, TypeError, "x must be a numeric array"),
        (np.array(["a", "b"]), {}, TypeError, "x must be a numeric array, got dtype <U1"),
        (np.array([object()]), {}, TypeError, "x must be a numeric array, got dtype object"),
        (np.array([1 + 2j]), {}, TypeError, "x must be real, got dtype complex128"),
        ([1.5, 2.0], {"dtype": np.int64}, TypeError, "x must hold integers, got non-integral values of dtype float64"),
        ([np.nan], {"dtype": np.int64}, TypeError, "x must hold integers"),
        (np.zeros((2, 3)), {"shape": (None, 2)}, ValueError, r"x must have shape \(k, 2\), got \(2, 3\)"),
        (np.zeros(3), {"shape": (None, 3)}, ValueError, r"x must have shape \(k, 3\), got \(3,\)"),
        (np.zeros(4), {"shape": (3,)}, ValueError, r"x must have shape \(3,\), got \(4,\)"),
        (np.zeros((0, 3)), {"allow_empty": False}, ValueError, r"x must not be empty, got shape \(0, 3\)"),
        ([1.0, np.nan, np.inf], {}, ValueError, r"x must be finite, got 2 NaN or infinite value\(s\)"),
    ],
)
def test_check_array_errors(x, kw, exc, match):
    with pytest.raises(exc, match=match):
        check_array(x, name="x", **kw)


def test_check_array_finite_off_and_empty_allowed():
    out = check_array([np.inf, np.nan], name="x", finite=False)
    assert np.isinf(out[0]) and np.isnan(out[1])
    assert check_array(np.zeros((0, 3)), name="x", shape=(None, 3)).shape == (0, 3)


# -- meshes and points ----------------------------------------------------------------


def test_check_mesh_accepts_and_converts():
    V, F = check_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert V.dtype == np.float64 and F.dtype == np.int64
    V, F = check_mesh(np.zeros((0, 3)), np.zeros((0, 3)), allow_empty=True)
    assert V.shape == (0, 3) and F.shape == (0, 3)


@pytest.mark.parametrize(
    "V, F, match, exc",
    [
        (np.zeros((3, 2)), [[0, 1, 2]], r"V must have shape \(k, 3\), got \(3, 2\)", ValueError),
        (np.zeros((3, 3)), [[0, 1]], r"F must have shape \(k, 3\), got \(1, 2\)", ValueError),
        (np.zeros((3, 3)), [[0, 1, 3]], r"F indices must lie in \[0, 3\) for 3 vertices, got range \[0, 3\]", ValueError),
        (np.zeros((3, 3)), [[-1, 1, 2]], r"F indices must lie in \[0, 3\)", ValueError),
        (np.zeros((3, 3)), [[0, 1, 1.5]], "F must hold integers", TypeError),
        (np.zeros((0, 3)), np.zeros((0, 3)), "V must not be empty", ValueError),
        (np.zeros((3, 3)), np.zeros((0, 3)), "F must not be empty", ValueError),
        ([[0, 0, np.nan]], [[0, 0, 0]], "V must be finite", ValueError),
    ],
)
def test_check_mesh_errors(V, F, match, exc):
    with pytest.raises(exc, match=match):
        check_mesh(V, F)


def test_check_vertices_faces_points_names():
    with pytest.raises(ValueError, match=r"W must have shape \(k, 3\)"):
        check_vertices(np.zeros(3), name="W")
    with pytest.raises(ValueError, match="W must not be empty"):
        check_vertices(np.zeros((0, 3)), name="W", allow_empty=False)
    with pytest.raises(ValueError, match=r"G indices must lie in \[0, 2\)"):
        check_faces([[0, 1, 2]], 2, name="G")
    assert check_faces(np.zeros((0, 3)), 0).shape == (0, 3)
    assert check_points([[1, 2]], dim=2).shape == (1, 2)
    with pytest.raises(ValueError, match=r"uv must have shape \(k, 2\)"):
        check_points([[1, 2, 3]], name="uv", dim=2)


# -- per-vertex arrays ----------------------------------------------------------------


def test_check_vertex_mask():
    np.testing.assert_array_equal(check_vertex_mask([1, 0, 1], 3), [True, False, True])
    m = np.array([True, False])
    out = check_vertex_mask(m, 2)
    assert out is not m and out.dtype == bool
    with pytest.raises(TypeError, match="mask must be a boolean array, got dtype float64"):
        check_vertex_mask([0.0, 1.0], 2)
    with pytest.raises(TypeError, match="sel must be a boolean array, got dtype int64"):
        check_vertex_mask([0, 2], 2, name="sel")
    with pytest.raises(ValueError, match=r"mask must have shape \(3,\), got \(2,\)"):
        check_vertex_mask([True, False], 3)


def test_check_vertex_values():
    assert check_vertex_values([1, 2], 2, name="d").dtype == np.float64
    assert check_vertex_values(np.zeros((2, 3)), 2, name="n", columns=3).shape == (2, 3)
    with pytest.raises(ValueError, match=r"d must have shape \(3,\), got \(2,\)"):
        check_vertex_values([1, 2], 3, name="d")
    with pytest.raises(ValueError, match=r"n must have shape \(2, 3\), got \(2, 2\)"):
        check_vertex_values(np.zeros((2, 2)), 2, name="n", columns=3)


# -- images ---------------------------------------------------------------------------


def test_check_image_mask_thresholds():
    np.testing.assert_array_equal(check_image_mask(np.array([[0, 127, 128, 255]], np.uint8)), [[False, False, True, True]])
    np.testing.assert_array_equal(check_image_mask(np.array([[0.2, 0.6]])), [[False, True]])
    b = np.array([[True, False]])
    out = check_image_mask(b)
    assert out is not b and out.dtype == bool
    assert check_image_mask(np.zeros((2, 3), bool), shape=(2, 3)).shape == (2, 3)


def test_check_image_mask_errors():
    with pytest.raises(ValueError, match=r"m must be a 2-D \(h, w\) mask, got shape \(2, 2, 3\)"):
        check_image_mask(np.zeros((2, 2, 3)), name="m")
    with pytest.raises(ValueError, match=r"mask must have shape \(3, 3\), got \(2, 2\)"):
        check_image_mask(np.zeros((2, 2)), shape=(3, 3))
    with pytest.raises(TypeError, match="mask must be a bool or uint8 mask, got dtype <U1"):
        check_image_mask(np.full((2, 2), "a"))


def test_check_image():
    img = np.zeros((2, 3, 3), np.uint8)
    img[0, 0] = 255
    out = check_image(img)
    assert out.dtype == np.float64 and out[0, 0, 0] == 255.0
    assert check_image(np.zeros((2, 3)), channels=None).shape == (2, 3)
    with pytest.raises(ValueError, match=r"img must have shape \(h, w, 3\), got \(2, 3\)"):
        check_image(np.zeros((2, 3)), name="img")
    with pytest.raises(ValueError, match=r"image must have shape \(h, w, 3\), got \(2, 3, 4\)"):
        check_image(np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match=r"image must be \(h, w\) or \(h, w, c\), got shape \(4,\)"):
        check_image(np.zeros(4), channels=None)


# -- scalars --------------------------------------------------------------------------


def test_scalar_checkers():
    assert check_positive(2, name="s") == 2.0
    assert check_nonnegative(0, name="s") == 0.0
    assert check_positive(np.float32(0.5), name="s") == 0.5
    for bad, exc, match in [
        (0, ValueError, "s must be > 0, got 0"),
        (-1.0, ValueError, "s must be > 0"),
        (np.nan, ValueError, "s must be finite"),
        (np.inf, ValueError, "s must be finite"),
        ("a", TypeError, "s must be a number, got str"),
        (True, TypeError, "s must be a number, got bool"),
        (None, TypeError, "s must be a number, got NoneType"),
    ]:
        with pytest.raises(exc, match=match):
            check_positive(bad, name="s")
    with pytest.raises(ValueError, match="s must be >= 0, got -0.1"):
        check_nonnegative(-0.1, name="s")
    with pytest.raises(ValueError, match="s must be finite"):
        check_nonnegative(np.inf, name="s")


def test_check_fps_bounds_every_frame_rate():
    assert check_fps(25, name="fps") == 25.0 and check_fps(0.1, name="fps") == 0.1 and check_fps(1000.0) == 1000.0
    for bad, exc, match in [
        (1e-300, ValueError, r"--fps must lie in \[0.1, 1000\] frames per second, got 1e-300"),
        (1000.5, ValueError, r"--fps must lie in \[0.1, 1000\]"),
        (0.0, ValueError, "--fps must be > 0"),
        (float("nan"), ValueError, "--fps must be finite"),
        ("25", TypeError, "--fps must be a number, got str"),
        (True, TypeError, "--fps must be a number, got bool"),
    ]:
        with pytest.raises(exc, match=match):
            check_fps(bad, name="--fps")


def test_check_int():
    assert check_int(3, name="n") == 3
    assert check_int(np.int16(4), name="n", minimum=0, maximum=4) == 4
    with pytest.raises(TypeError, match="n must be an integer, got float 3.0"):
        check_int(3.0, name="n")
    with pytest.raises(TypeError, match="n must be an integer, got bool"):
        check_int(True, name="n")
    with pytest.raises(TypeError, match="n must be an integer, got bool np.True_"):
        check_int(np.bool_(True), name="n")
    with pytest.raises(ValueError, match="n must be >= 1, got 0"):
        check_int(0, name="n", minimum=1)
    with pytest.raises(ValueError, match="n must be <= 5, got 6"):
        check_int(6, name="n", maximum=5)


def test_check_choice():
    assert check_choice("a", ("a", "b"), name="mode") == "a"
    with pytest.raises(ValueError, match=r"mode must be one of \{'a', 'b'\}, got 'c'"):
        check_choice("c", ("a", "b"), name="mode")
    with pytest.raises(ValueError, match="mode must be one of"):
        check_choice(None, ("a",), name="mode")


def test_check_rng():
    g = np.random.default_rng(1)
    assert check_rng(g) is g
    a, b = check_rng(7), check_rng(np.int64(7))
    assert a.integers(1 << 30) == b.integers(1 << 30)
    assert isinstance(check_rng(None), np.random.Generator)
    for bad in (1.5, True, np.random.RandomState(0), "seed"):
        with pytest.raises(TypeError, match="rng must be a numpy Generator, an int seed or None"):
            check_rng(bad)


def test_check_progress():
    from toolkit.checks import check_progress

    got = []
    check_progress(got.append)("a")
    assert got == ["a"]
    check_progress(False)("dropped")
    check_progress(None)("dropped")
    with pytest.raises(TypeError, match="progress must be a bool or a callable, got int"):
        check_progress(3)


def test_check_progress_true_prints_to_stderr(capsys):
    from toolkit.checks import check_progress

    check_progress(True)("hello")
    assert capsys.readouterr().err == "hello\n"


def test_content_checks():
    from toolkit.checks import image_content_problem, mask_content_problem

    rng = np.random.default_rng(0)
    assert image_content_problem(np.zeros((40, 50, 3), np.uint8)) == "all black"
    assert image_content_problem(np.full((40, 50, 3), 255, np.uint8)) == "saturated"
    assert image_content_problem(np.full((40, 50), 128, np.uint8)) == "uniform"
    assert image_content_problem(np.zeros((0, 5, 3), np.uint8)) == "empty"
    assert image_content_problem(rng.integers(0, 255, (40, 50, 3), dtype=np.uint8)) is None
    m = np.zeros((30, 30), bool)
    assert mask_content_problem(m) == "all background"
    assert mask_content_problem(~m) == "all foreground"
    m[10:20, 12:18] = True
    assert mask_content_problem(m) is None


def test_silhouette_problems_find_the_camera_that_disagrees():
    from toolkit.camera import look_at
    from toolkit.checks import silhouette_agreement, silhouette_problems

    # six cameras around a box-shaped "person"; their silhouettes by projecting its points
    cams = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1.0], size=(64, 64), focal_px=60)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 6, endpoint=False))]
    g = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 12), np.linspace(-0.15, 0.15, 10), np.linspace(0.1, 1.8, 40),
                             indexing="ij"), -1).reshape(-1, 3)
    masks = []
    for c in cams:
        m = np.zeros((64, 64), bool)
        uv = np.rint(c.project(g)).astype(int)
        m[uv[:, 1], uv[:, 0]] = True
        masks.append(m)
    agr = silhouette_agreement(masks, cams)
    assert agr.hull_voxels > 0 and np.all(agr.agreement > 0.6)
    names = [c.name for c in cams]
    rig = dict(zip(names, cams))
    assert silhouette_problems({0: (names, masks)}, rig) == ([], None)
    bad = [np.roll(m, 6, axis=1) if i == 3 else m for i, m in enumerate(masks)]  # off: told
    warnings, refusal = silhouette_problems({0: (names, bad)}, rig)
    assert refusal is None and len(warnings) == 1 and "camera 'c3': silhouettes disagree" in warnings[0], warnings
    bad = [np.roll(m, 20, axis=1) if i == 3 else m for i, m in enumerate(masks)]  # far off: the hull is empty
    warnings, refusal = silhouette_problems({0: (names, bad)}, rig)
    assert "empty visual hull" in refusal and "without camera 'c3' they do" in refusal
    full = [np.ones_like(m) if i == 2 else m for i, m in enumerate(masks)]
    assert "camera 'c2': masks all foreground" in silhouette_problems({0: (names, full)}, rig)[0][0]
    empty = [np.zeros_like(m) for m in masks]
    assert "no person to reconstruct" in silhouette_problems({0: (names, empty), 1: (names, empty)}, rig)[1]


def test_check_finite_number():
    from toolkit.checks import check_finite_number

    assert check_finite_number(3, name="x") == 3.0
    for bad, exc in ((True, TypeError), ("25", TypeError), (float("nan"), ValueError), ([1], TypeError)):
        with pytest.raises(exc, match="x must be"):
            check_finite_number(bad, name="x")
    with pytest.raises(ValueError, match="x must be <= 2"):
        check_finite_number(3, name="x", maximum=2)
