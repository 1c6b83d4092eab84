"""Tests of toolkit.camera: projection against OpenCV, rays, rig files, aniposelib."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.camera import Camera, Rig, apply_affine_color, look_at
from toolkit.rig_file import RIG_FORMAT, RigFileError, read_rig, write_rig

DIST = np.array([-0.28, 0.09, 0.0015, -0.002, -0.012])


def make_camera(name: str = "c0", *, dist=DIST, size=(640, 480), seed: int = 0, **kw) -> Camera:
    rng = np.random.default_rng(seed)
    K = np.array([[520.0 + 30 * rng.random(), 0.0, 318.5], [0.0, 515.0 + 30 * rng.random(), 242.0], [0, 0, 1]])
    R = Rotation.from_rotvec(rng.normal(scale=0.5, size=3)).as_matrix()
    t = rng.normal(size=3) + [0, 0, 4.0]
    return Camera(name, size, K, dist=np.asarray(dist, float), R=R, t=t, **kw)


def points_in_view(cam: Camera, k: int, seed: int = 1) -> np.ndarray:
    """World points that project inside the image, 1.5 to 6 m in front."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(k, 2))
    o, d = cam.rays(uv)
    depth = rng.uniform(1.5, 6.0, size=(k, 1))
    return o + d * depth / (d @ cam.forward)[:, None]


def rig3() -> Rig:
    cams = (
        make_camera("c0", seed=0),
        make_camera("c1", seed=1, color_transform=np.hstack([np.eye(3) * 1.1, np.ones((3, 1))])),
        make_camera("c2", seed=2, dist=np.zeros(5)),
    )
    return Rig(cams, error_px=0.21, metadata={"note": "test"})


# -- projection -----------------------------------------------------------------------


@pytest.mark.parametrize("dist", [np.zeros(5), DIST])
def test_project_matches_cv2_project_points(dist):
    cam = make_camera(dist=dist, seed=3)
    rng = np.random.default_rng(4)
    X = rng.normal(size=(200, 3)) * 2  # some in front, some behind the camera
    ref, _ = cv2.projectPoints(X.reshape(-1, 1, 3), cam.rvec, cam.t, cam.K, cam.dist)
    np.testing.assert_allclose(cam.project(X), ref.reshape(-1, 2), rtol=1e-9, atol=1e-7)
    # a point on the camera plane (z = 0): OpenCV divides by 1, and so do we
    cam0 = Camera("z", (640, 480), cam.K, dist=dist)
    X0 = np.array([[0.1, -0.2, 0.0]])
    ref0, _ = cv2.projectPoints(X0.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(cam0.project(X0), ref0.reshape(-1, 2), rtol=1e-12)


@pytest.mark.parametrize("dist", [np.zeros(5), DIST])
def test_project_with_depth_is_project_and_depth_and_the_compiled_pass_is_the_plain_one(dist):
    from toolkit.camera import _to_pixels_loop

    cam = make_camera(dist=dist, seed=5)
    X = np.random.default_rng(6).normal(size=(300, 3)) * 2
    uv, z = cam.project_with_depth(X)
    np.testing.assert_array_equal(uv, cam.project(X))
    np.testing.assert_array_equal(z, cam.depth(X))
    plain = np.empty_like(uv)
    _to_pixels_loop(X @ cam.R.T + cam.t, cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2], *cam.dist.tolist(),
                    cam.has_distortion, plain)
    np.testing.assert_array_equal(uv, plain)
    assert cam.has_distortion == bool(np.any(dist))


def test_project_by_hand():
    K = np.array([[100.0, 0, 50], [0, 200.0, 40], [0, 0, 1]])
    cam = Camera("h", (100, 80), K, t=[0, 0, 2.0])
    # X = (0.2, -0.1, 0) -> camera (0.2, -0.1, 2): u = 100 * 0.1 + 50, v = 200 * -0.05 + 40
    np.testing.assert_allclose(cam.project([[0.2, -0.1, 0.0]]), [[60.0, 30.0]])
    np.testing.assert_allclose(cam.depth([[0.2, -0.1, 0.0], [0, 0, -3.0]]), [2.0, -1.0])
    np.testing.assert_allclose(cam.centre, [0, 0, -2.0])
    np.testing.assert_allclose(cam.forward, [0, 0, 1.0])
    np.testing.assert_allclose(cam.P, K @ np.hstack([np.eye(3), [[0], [0], [2.0]]]))
    # radial distortion k1 = 0.1: x = 0.1, y = -0.05, r^2 = 0.0125, scale 1.00125
    cam_d = Camera("h", (100, 80), K, dist=[0.1, 0, 0, 0, 0], t=[0, 0, 2.0])
    np.testing.assert_allclose(cam_d.project([[0.2, -0.1, 0.0]]), [[50 + 10 * 1.00125, 40 - 10 * 1.00125]])
    assert cam.project(np.zeros((0, 3))).shape == (0, 2)


@pytest.mark.parametrize("dist", [np.zeros(5), DIST])
def test_rays_round_trip(dist):
    cam = make_camera(dist=dist, seed=5)
    uv = np.stack(np.meshgrid(np.linspace(0, cam.width - 1, 17), np.linspace(0, cam.height - 1, 13)), -1).reshape(-1, 2)
    o, d = cam.rays(uv)
    np.testing.assert_allclose(o, np.broadcast_to(cam.centre, o.shape))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.all(d @ cam.forward > 0)
    for s in (0.5, 3.0):
        np.testing.assert_allclose(cam.project(o + s * d), uv, atol=1e-6)
    # and the other way round
    X = points_in_view(cam, 50)
    o, d = cam.rays(cam.project(X))
    v = X - o
    np.testing.assert_allclose(v / np.linalg.norm(v, axis=1, keepdims=True), d, atol=1e-9)


def test_normalized_rays_by_hand():
    K = np.array([[100.0, 0, 50], [0, 200.0, 40], [0, 0, 1]])
    cam = Camera("h", (100, 80), K)
    np.testing.assert_allclose(cam.normalized_rays([[60.0, 30.0], [50, 40]]), [[0.1, -0.05, 1.0], [0, 0, 1.0]])
    assert cam.normalized_rays(np.zeros((0, 2))).shape == (0, 3)
    o, d = cam.rays(np.zeros((0, 2)))
    assert o.shape == (0, 3) and d.shape == (0, 3)


def test_pixel_grid_row_major():
    cam = Camera("g", (3, 2), np.array([[1.0, 0, 1], [0, 1.0, 0.5], [0, 0, 1]]))
    np.testing.assert_array_equal(cam.pixel_grid(), [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])


@pytest.mark.parametrize("factor", [0.5, 0.25, 2.0])
def test_scaled_camera_keeps_pixel_centres_consistent(factor):
    cam = make_camera(size=(640, 480), seed=6)
    X = points_in_view(cam, 30)
    sc = cam.scaled(factor)
    assert sc.size == (round(640 * factor), round(480 * factor))
    np.testing.assert_allclose(sc.project(X), factor * (cam.project(X) + 0.5) - 0.5, atol=1e-9)
    np.testing.assert_array_equal(sc.dist, cam.dist)
    with pytest.raises(ValueError, match="factor must be > 0"):
        cam.scaled(0.0)


def test_projection_invariant_under_joint_rotation():
    cam = make_camera(seed=7)
    X = points_in_view(cam, 20)
    Q = Rotation.from_rotvec([0.3, 0.2, -0.9]).as_matrix()
    cam_q = cam.with_pose(cam.R @ Q.T, cam.t)
    np.testing.assert_allclose(cam_q.project(X @ Q.T), cam.project(X), atol=1e-9)
    np.testing.assert_allclose(cam_q.centre, Q @ cam.centre)


def test_look_at_by_hand():
    cam = look_at("l", [0.0, -3.0, 1.0], [0.0, 0.0, 1.0], size=(101, 81), focal_px=100.0)
    np.testing.assert_allclose(cam.R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(cam.centre, [0, -3, 1])
    np.testing.assert_allclose(cam.project([[0.0, 0.0, 1.0]]), [[50.0, 40.0]])
    # world up is image up (smaller v); world +x is image right
    uv = cam.project([[0.0, 0.0, 2.0], [1.0, 0.0, 1.0]])
    assert uv[0, 1] < 40 and uv[1, 0] > 50
    with pytest.raises(ValueError, match="eye and target must differ"):
        look_at("l", [1, 1, 1], [1, 1, 1], size=(10, 10), focal_px=10)
    with pytest.raises(ValueError, match="up must not be parallel"):
        look_at("l", [0, 0, 5], [0, 0, 0], size=(10, 10), focal_px=10)
    with pytest.raises(ValueError, match="focal_px must be > 0"):
        look_at("l", [0, -1, 0], [0, 0, 0], size=(10, 10), focal_px=-1)


# -- camera validation ----------------------------------------------------------------

K0 = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])


@pytest.mark.parametrize(
    "kw, exc, match",
    [
        ({"name": ""}, ValueError, "camera name must be a non-empty string"),
        ({"size": (0, 10)}, ValueError, r"camera 'c': size must be \(width, height\) > 0"),
        ({"size": (10,)}, ValueError, r"size must be \(width, height\)"),
        ({"size": (10.5, 8)}, ValueError, r"size must be \(width, height\)"),
        ({"K": np.eye(2)}, ValueError, r"camera 'c' K must have shape \(3, 3\)"),
        ({"K": np.diag([-1.0, 1, 1])}, ValueError, "K must be"),
        ({"K": K0 + [[0, 0, 0], [0, 0, 0], [1, 0, 0]]}, ValueError, "K must be"),
        ({"K": K0 + [[0, 2.0, 0], [0, 0, 0], [0, 0, 0]]}, ValueError, r"K must have zero skew"),
        ({"dist": np.zeros(8)}, ValueError, "dist must have 5 values"),
        ({"dist": [np.nan, 0, 0, 0, 0]}, ValueError, "camera 'c' dist must be finite"),
        ({"R": np.diag([1.0, 1, -1])}, ValueError, r"R must be a rotation"),
        ({"R": np.ones((3, 3))}, ValueError, r"R must be a rotation"),
        ({"R": np.zeros((2, 2))}, ValueError, r"R must be \(3, 3\) or a Rodrigues"),
        ({"t": np.zeros(2)}, ValueError, r"camera 'c' t must have shape \(3,\)"),
        ({"color_transform": np.eye(3)}, ValueError, r"color_transform must have shape \(3, 4\)"),
    ],
)
def test_camera_validation(kw, exc, match):
    args = {"name": "c", "size": (100, 80), "K": K0}
    args.update(kw)
    with pytest.raises(exc, match=match):
        Camera(**args)


def test_camera_accepts_rodrigues_short_dist_and_is_read_only():
    cam = Camera("c", [100, 80], K0, dist=[0.1, 0.01], R=[0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(cam.R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_array_equal(cam.dist, [0.1, 0.01, 0, 0, 0])
    assert cam.size == (100, 80) and cam.width == 100 and cam.height == 80
    assert cam.has_distortion and not Camera("d", (1, 1), K0).has_distortion
    with pytest.raises(ValueError, match="read-only"):
        cam.K[0, 0] = 5
    np.testing.assert_allclose(cam.rvec, [0, 0, math.pi / 2])
    assert "fx=100.0" in repr(cam)


def test_project_bad_input():
    cam = Camera("c", (100, 80), K0)
    with pytest.raises(ValueError, match=r"X must have shape \(k, 3\)"):
        cam.project([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="X must be finite"):
        cam.project([[np.nan, 0, 1]])
    with pytest.raises(ValueError, match=r"uv must have shape \(k, 2\)"):
        cam.rays([[1.0, 2.0, 3.0]])


# -- colour ---------------------------------------------------------------------------


def test_color_transform_by_hand():
    img = np.array([[[10, 20, 30], [250, 0, 100]]], np.uint8)
    A = np.array([[2.0, 0, 0, 1.0], [0, 1, 0, -30.0], [0, 0, 0.5, 0.2]])
    out = apply_affine_color(img, A)
    np.testing.assert_array_equal(out, [[[21, 0, 15], [255, 0, 50]]])  # rounded and clipped
    cam = Camera("c", (2, 1), K0, color_transform=A)
    np.testing.assert_array_equal(cam.apply_color_transform(img), out)
    np.testing.assert_array_equal(Camera("c", (2, 1), K0).apply_color_transform(img), img)
    with pytest.raises(ValueError, match=r"image must have shape \(h, w, 3\)"):
        apply_affine_color(np.zeros((2, 2)), A)
    with pytest.raises(ValueError, match=r"A must have shape \(3, 4\)"):
        apply_affine_color(img, np.eye(3))


# -- rigs -----------------------------------------------------------------------------


def test_rig_container():
    rig = rig3()
    assert len(rig) == 3 and rig.names == ["c0", "c1", "c2"]
    assert rig["c1"] is rig[1]
    assert [c.name for c in rig] == rig.names
    assert rig.subset(["c2", "c0"]).names == ["c2", "c0"]
    assert rig.scaled(0.5)[0].size == (320, 240)
    with pytest.raises(KeyError, match="no camera named 'c9'"):
        rig["c9"]
    with pytest.raises(ValueError, match="a rig needs at least one camera"):
        Rig(())
    with pytest.raises(ValueError, match=r"camera names must be unique, repeated: \['c0'\]"):
        Rig((make_camera("c0"), make_camera("c0", seed=1)))
    with pytest.raises(TypeError, match="rig cameras must be Camera objects, got str"):
        Rig(("c0",))


def test_rig_file_round_trip(tmp_path):
    rig = rig3()
    p = tmp_path / "rig.toml"
    write_rig(rig, p)
    back = read_rig(p)
    assert back.names == rig.names and back.error_px == pytest.approx(0.21)
    assert back.metadata["note"] == "test" and back.metadata["units"] == "m" and back.metadata["up"] == "+z"
    for a, b in zip(rig, back):
        assert a.size == b.size
        np.testing.assert_array_equal(a.K, b.K)
        np.testing.assert_array_equal(a.dist, b.dist)
        np.testing.assert_allclose(a.R, b.R, atol=1e-14)
        np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(back[1].color_transform, rig[1].color_transform)
    assert back[0].color_transform is None
    text = p.read_text()
    assert f'format = "{RIG_FORMAT}"' in text and "[cam_2]" in text
    assert not list(tmp_path.glob("*.tmp*"))
    # writing what was read reads back the same again
    write_rig(back, tmp_path / "again.toml")
    again = read_rig(tmp_path / "again.toml")
    for a, b in zip(back, again):
        np.testing.assert_allclose(a.R, b.R, atol=1e-14)
        np.testing.assert_array_equal(a.K, b.K)


def test_written_rig_loads_in_aniposelib_and_reprojects_the_same(tmp_path):
    from aniposelib.cameras import CameraGroup

    rig = rig3()
    p = tmp_path / "rig.toml"
    write_rig(rig, p)
    group = CameraGroup.load(str(p))
    assert group.get_names() == rig.names
    for cam, ani in zip(rig, group.cameras):
        X = points_in_view(cam, 40)
        np.testing.assert_allclose(ani.project(X).reshape(-1, 2), cam.project(X), atol=1e-9)
        assert tuple(ani.get_size()) == cam.size
    # and the other way: aniposelib's own dump reads back
    group.dump(str(tmp_path / "calibration.toml"))
    back = read_rig(tmp_path / "calibration.toml")
    for cam, b in zip(rig, back):
        np.testing.assert_allclose(b.project(points_in_view(cam, 5)), cam.project(points_in_view(cam, 5)), atol=1e-9)


def test_write_rig_bad_input(tmp_path):
    with pytest.raises(TypeError, match="rig must be a Rig, got list"):
        write_rig([make_camera()], tmp_path / "r.toml")


GOOD_CAM = """
[cam_0]
name = "c0"
size = [100, 80]
matrix = [[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]]
distortions = [0.0, 0.0, 0.0, 0.0, 0.0]
rotation = [0.0, 0.0, 0.0]
translation = [0.0, 0.0, 2.0]
"""


@pytest.mark.parametrize(
    "text, match",
    [
        ("[metadata]\nformat = 'studiocap-rig/2'\n" + GOOD_CAM, r"rig format version 'studiocap-rig/2' is not supported"),
        ("[metadata]\nformat = 'other-thing/1'\n" + GOOD_CAM, r"metadata.format is 'other-thing/1', not a studiocap-rig"),
        ("[metadata]\nformat = 'studiocap-rig/1'\n", r"no \[cam_i\] sections"),
        (GOOD_CAM.replace('name = "c0"\n', ""), r"\[cam_0\] lacks the key 'name'"),
        (GOOD_CAM.replace("translation = [0.0, 0.0, 2.0]\n", ""), r"\[cam_0\] lacks the key 'translation'"),
        (GOOD_CAM.replace("[0.0, 0.0, 1.0]]", "]").replace("], ]", "]]"), r"\[cam_0\] camera 'c0' K must have shape \(3, 3\)"),
        (GOOD_CAM.replace("rotation = [0.0, 0.0, 0.0]", "rotation = [0.0, 0.0]"), r"\[cam_0\] rotation must have shape \(3,\)"),
        (GOOD_CAM.replace("size = [100, 80]", "size = [100]"), r"\[cam_0\] camera 'c0': size must be"),
        (GOOD_CAM.replace("cam_0", "cam_1"), r"numbered cam_0 .. cam_0 without gaps"),
        (GOOD_CAM.replace("cam_0", "cam_x"), "camera sections must be named cam_0 .. cam_n"),
        (GOOD_CAM + GOOD_CAM.replace("cam_0", "cam_1"), r"camera names must be unique"),
        ("this is [not toml", "not valid TOML"),
        ("[metadata]\nunits = 'mm'\n" + GOOD_CAM, r"metadata.units = 'mm' is not supported; studiocap reads rigs in metres"),
        ("[metadata]\nunits = 1000\n" + GOOD_CAM, r"metadata.units = 1000 is not supported"),
        ("[metadata]\nup = '-z'\n" + GOOD_CAM, r"metadata.up = '-z' is not supported; .* a world with \+Z up"),
        ("up = 'y'\n" + GOOD_CAM, r"bad_rig.toml: up = 'y' is not supported"),  # misplaced, still meant
    ],
)
def test_read_rig_errors_name_the_file(tmp_path, text, match):
    p = tmp_path / "bad_rig.toml"
    p.write_text(text)
    with pytest.raises(RigFileError, match=match) as info:
        read_rig(p)
    assert str(p) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_read_rig_takes_metres_and_z_up_in_any_spelling_and_warns_of_stray_keys(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text("scale = 1000\n[metadata]\nunits = 'metres'\nup = '+Z'\nnote = 'kept'\n" + GOOD_CAM)
    with pytest.warns(UserWarning, match=r"rig.toml: top-level key\(s\) 'scale' ignored"):
        rig = read_rig(p)
    assert rig.metadata["note"] == "kept" and rig.names == ["c0"]


def test_read_rig_missing_file_and_plain_calibration(tmp_path):
    with pytest.raises(RigFileError, match="no such rig file"):
        read_rig(tmp_path / "nope.toml")
    p = tmp_path / "calibration.toml"
    p.write_text(GOOD_CAM + "\n[metadata]\nadjusted = false\nerror = 0.5\n")
    rig = read_rig(p)
    assert rig.names == ["c0"] and rig.error_px is None
    np.testing.assert_allclose(rig[0].project([[0.0, 0.0, 0.0]]), [[50.0, 40.0]])


def test_check_cameras_accepts_sequences_and_names_bad_elements():
    from toolkit.camera import check_cameras, look_at

    cam = look_at("a", [3.0, 0.0, 1.0], [0.0, 0.0, 1.0], size=(32, 32), focal_px=30.0)
    assert check_cameras([cam, cam]) == (cam, cam)
    assert check_cameras([], allow_empty=True) == ()
    with pytest.raises(ValueError, match="cameras must not be empty"):
        check_cameras([])
    with pytest.raises(TypeError, match="got a single Camera"):
        check_cameras(cam)
    with pytest.raises(TypeError, match=r"views must hold Camera objects: views\[1\] must be a Camera, got int"):
        check_cameras([cam, 3], name="views")
    with pytest.raises(TypeError, match="sequence of Camera objects, got int"):
        check_cameras(5)


def test_check_camera_names_the_argument():
    from toolkit.camera import check_camera

    cam = look_at("a", [3.0, 0.0, 1.0], [0.0, 0.0, 1.0], size=(32, 32), focal_px=30.0)
    assert check_camera(cam) is cam
    with pytest.raises(TypeError, match="view must be a Camera, got list"):
        check_camera([cam], name="view")


def test_in_image_by_hand():
    # the image area of a 4 x 3 camera is [-0.5, 3.5] x [-0.5, 2.5], borders included
    cam = look_at("a", [3.0, 0.0, 1.0], [0.0, 0.0, 1.0], size=(4, 3), focal_px=3.0)
    uv = np.array([[-0.5, -0.5], [3.5, 2.5], [0.0, 0.0], [-0.51, 1.0], [3.51, 1.0], [1.0, 2.51],
                   [np.nan, 1.0], [np.inf, 1.0], [1.0, -np.inf]])
    np.testing.assert_array_equal(cam.in_image(uv), [True, True, True, False, False, False, False, False, False])
    assert cam.in_image(np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError, match=r"uv must have shape \(k, 2\), got \(3,\)"):
        cam.in_image([1.0, 2.0, 3.0])
