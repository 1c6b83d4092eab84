"""The whole calibration on simulated studio footage (small size), on real photos, and its errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.compare import compare_rigs
from calib.detect import CameraDetections, Detection, detect_board
from calib.pipeline import calibrate_images
from calib.solve import calibrate_rig
from studiocap.simulate.boards import write_calibration_footage
from studiocap.simulate.rig import color_responses, studio_rig

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

SIZE = 480  # the figures are for 1004 px: bench/bench_calibrate.py measures those
# The README figures are for the studio model as given (intrinsics_model="given"); the automatic
# model choice on this 480 px footage gives a camera centre error of 10 mm (issue 15 report).
STUDIO = dict(fix_k3=True, zero_tangent=True, fix_aspect=True, intrinsics_model="given")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    rig = studio_rig(size=(SIZE, SIZE))
    out = tmp_path_factory.mktemp("calib_footage")
    # 64 board poses (80 until session 14: a third of the file's time for the same margins;
    # measured with 64: focal 0.09 %, centre 3.7 mm, rotation 0.11 deg, RMS 0.20 px)
    footage = write_calibration_footage(out, rig, n_frames=64, color_responses=color_responses(8), rng=1)
    return rig, out, footage


@pytest.fixture(scope="module")
def calibrated(studio):
    _, out, footage = studio
    return calibrate_images(out, footage.board, **STUDIO)


def test_simulated_studio_figures(studio, calibrated):
    rig, _, _ = studio
    res = calibrated
    assert res.rig.names == rig.names
    e = compare_rigs(res.rig, rig)
    assert e.focal_rel.max() < 0.005  # issue: < 0.5 %
    assert e.centre_m.max() < 0.005  # issue: < 5 mm
    # issue: < 0.1 deg at 1004 px; an image pixel here is 1004 / 480 times wider
    assert e.rotation_deg.max() < 0.1 * 1004 / SIZE * 1.2
    assert res.rig.error_px < 0.3
    assert abs(e.scale - 1) < 0.002  # metric scale from the board
    assert e.up_deg < 0.1  # +Z up from the floor boards
    # floor at z = 0: the true heights come back without any alignment
    np.testing.assert_allclose([c.centre[2] for c in res.rig], [c.centre[2] for c in rig], atol=0.01)


def test_color_difference_reduced(calibrated):
    col = calibrated.color
    assert col is not None and col.linked.all()
    assert col.reduction >= 0.8  # issue: >= 80 %
    for c in calibrated.rig:
        assert c.color_transform is not None
    np.testing.assert_allclose(calibrated.rig[0].color_transform, np.hstack([np.eye(3), np.zeros((3, 1))]))


def test_repeatable(studio, calibrated):
    _, _, footage = studio
    again = calibrate_rig(calibrated.detections, footage.board, workers=1, **STUDIO)
    for a, b in zip(again.rig, calibrated.rig):
        np.testing.assert_array_equal(a.K, b.K)
        np.testing.assert_array_equal(a.t, b.t)


def test_world_from_one_floor_board(studio, calibrated):
    rig, _, footage = studio
    f = int(next(i for i in np.flatnonzero(footage.on_floor) if i in calibrated.calibration.board_poses))
    res = calibrate_rig(calibrated.detections, footage.board, world=("board", f), **STUDIO)
    assert "board of frame" in res.world.description
    # the chosen board lies at z = 0 with its corners where the truth has them, up to its own pose
    T = res.board_poses[f]
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=2e-3)
    np.testing.assert_allclose(T[:3, 3], 0, atol=1e-9)
    heights = [c.centre[2] for c in res.rig]
    # one 0.8 m board sets the floor's tilt less well than all floor boards: 3 cm at 4 m
    np.testing.assert_allclose(heights, [c.centre[2] for c in rig], atol=0.03)


def test_locked_intrinsics_are_kept(studio, calibrated):
    rig, _, footage = studio
    known = {"c1": rig["c1"]}
    # three neighbouring cameras (a connected rig) are enough to see the lock hold
    res = calibrate_rig(calibrated.detections[:3], footage.board, known=known, **STUDIO)
    assert res.rig.names == ["c0", "c1", "c2"]
    np.testing.assert_array_equal(res.rig["c1"].K, rig["c1"].K)
    np.testing.assert_array_equal(res.rig["c1"].dist, rig["c1"].dist)
    with pytest.raises(ValueError, match="known names cameras not in the detections"):
        calibrate_rig(calibrated.detections, footage.board, known={"cX": rig[0]})


def dets_for(names, frames_seen, n_frames=6):
    d = Detection(np.arange(12), np.random.default_rng(0).uniform(0, 100, (12, 2)), False)
    return [CameraDetections(n, (100, 100), [d if f in fs else None for f in range(n_frames)]) for n, fs in zip(names, frames_seen)]


def test_camera_that_never_sees_the_board():
    board = Board("charuco", 5, 4, 0.04, 0.03, "DICT_4X4_50")
    dets = dets_for(["c0", "c1", "c2"], [{0, 1, 2, 3}, {1, 2, 3}, set()])
    with pytest.raises(ValueError, match=r"c2 never saw the board.*c0 4/6, c1 3/6, c2 0/6"):
        calibrate_rig(dets, board)


def test_bad_options():
    board = Board("charuco", 5, 4, 0.04, 0.03, "DICT_4X4_50")
    dets = dets_for(["c0"], [{0, 1, 2}])
    with pytest.raises(ValueError, match="reference must name a camera"):
        calibrate_rig(dets, board, reference="c9")
    with pytest.raises(ValueError, match="world must be 'floor' or"):
        calibrate_rig(dets, board, world="ceiling")
    with pytest.raises(ValueError, match="at least one camera"):
        calibrate_rig([], board)
    with pytest.raises(TypeError, match="must be CameraDetections"):
        calibrate_rig(["c0"], board)


def test_disconnected_rig_names_the_cameras(studio, calibrated):
    _, _, footage = studio
    dets = list(calibrated.detections[:3])
    # camera c2 keeps only frames that c0 and c1 did not see
    seen01 = {f for d in dets[:2] for f, x in enumerate(d.frames) if x is not None}
    dets[2] = dets[2]._replace(frames=[None if f in seen01 else x for f, x in enumerate(dets[2].frames)])
    if dets[2].n_detected < 3:
        pytest.skip("c2 has too few views of its own in this footage")
    with pytest.raises(ValueError, match=r"camera\(s\) c2 share no board view"):
        calibrate_rig(dets, footage.board, **STUDIO)


def test_real_stereo_pair_as_a_rig(opencv_chessboard_dir):
    board = Board("chessboard", 10, 7, 0.025)  # 9 x 6 inner corners; the true square size is not published
    cams = []
    for side in ("left", "right"):
        files = sorted(opencv_chessboard_dir.glob(f"{side}*.jpg"))
        frames = [detect_board(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), board) for f in files]
        cams.append(CameraDetections(side, (640, 480), frames))
    res = calibrate_rig(cams, board)
    assert res.rig.names == ["left", "right"]
    assert res.rig.error_px < 0.5
    assert res.overlap[0, 1] >= 10
    # the two cameras of the pair sit side by side, a few centimetres apart (for 25 mm squares), looking the same way
    base = np.linalg.norm(res.rig[0].centre - res.rig[1].centre)
    assert 0.01 < base < 0.5
    assert res.rig[0].forward @ res.rig[1].forward > np.cos(np.radians(10))


def test_automatic_camera_model_on_the_same_footage(studio, calibrated):
    # calibrate's default: the model chosen per camera by held-out error, the adjustment
    # held within 3 standard deviations of each camera's own estimate
    rig, _, footage = studio
    lines: list[str] = []
    res = calibrate_rig(calibrated.detections, footage.board, progress=lines.append)
    e = compare_rigs(res.rig, rig)
    assert e.focal_rel.max() < 0.005 and res.rig.error_px < 0.3
    assert e.centre_m.max() < 0.010  # 4.0 mm measured at 480 px (3.7 mm with the studio model given)
    assert e.rotation_deg.max() < 0.1 * 1004 / SIZE
    assert all(m is not None and "k3" not in m.free for m in res.models)  # the truth has no k3
    assert "held: " in "\n".join(lines)


def test_half_turn_symmetric_chessboard_is_warned_about():
    # a board that never moves: the shared views cannot tell the two numberings apart
    from calib.solve import calibrate_rig
    from toolkit.camera import Camera

    board, cams, dets = _symmetric_rig_detections(moving=False)
    known = {c.name: Camera(c.name, c.size, c.K) for c in cams}
    with pytest.warns(UserWarning, match="looks the same turned by 180 degrees, and the views shared by"):
        calibrate_rig(dets, board, known=known)


def _symmetric_rig_detections(moving: bool, reverse_cam: int = 1):
    """Three cameras around a 7 x 5-square chessboard (half-turn symmetric), exact corners."""
    from calib.boards import Board
    from calib.detect import CameraDetections, Detection
    from toolkit.camera import look_at

    board = Board("chessboard", 7, 5, 0.1)
    cams = [look_at(f"c{i}", [2.5 * np.cos(a), 2.5 * np.sin(a), 1.8], [0, 0, 0.6], size=(640, 480), focal_px=500.0)
            for i, a in enumerate([0.2, 1.6, 3.3])]
    rng = np.random.default_rng(3)
    pts = board.corner_points() - board.corner_points().mean(axis=0)
    frames: list[list] = [[] for _ in cams]
    for f in range(12):
        ang = rng.normal(0, 0.35, 3) if moving else np.array([0.3, 0.2, 0.1])
        R = cv2.Rodrigues(ang + np.array([np.pi / 2, 0, 0]))[0]  # board standing up, facing the cameras
        X = pts @ R.T + (np.r_[rng.normal(0, 0.15, 2), 0.6] if moving else np.array([0, 0, 0.6]))
        for c, cam in enumerate(cams):
            uv = cam.project(X) + rng.normal(0, 0.1, (len(X), 2))
            ok = np.all(uv > 0) and np.all(uv < [639, 479]) and np.all(cam.depth(X) > 0)
            if c == reverse_cam:
                uv = uv[::-1]
            frames[c].append(Detection(np.arange(len(X)), uv, False) if ok else None)
    dets = [CameraDetections(cam.name, (640, 480), fr) for cam, fr in zip(cams, frames)]
    return board, cams, dets


def _relative_angle_deg(a, b, A, B):
    R_true = B.R @ A.R.T
    R_est = b.R @ a.R.T
    return np.degrees(np.arccos(np.clip((np.trace(R_true.T @ R_est) - 1) / 2, -1, 1)))


def test_symmetric_board_numbering_made_consistent_across_cameras():
    from calib.solve import calibrate_rig
    from toolkit.camera import Camera

    board, cams, dets = _symmetric_rig_detections(moving=True)
    known = {c.name: Camera(c.name, c.size, c.K) for c in cams}
    lines: list[str] = []
    res = calibrate_rig(dets, board, known=known, progress=lines.append)
    assert any("numbering reversed in c1" in line for line in lines)
    rig = res.rig
    for i in (1, 2):
        assert _relative_angle_deg(rig[0], rig[i], cams[0], cams[i]) < 1.0
