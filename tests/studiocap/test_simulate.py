"""Tests of the simulated studio: actor, motion, session and ``studiocap simulate``."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from ingest.background import subtract_background
from ingest.take import Take
from studiocap.cli import main
from studiocap.simulate.actor import REGIONS, actor_albedo, axial_coordinate, dynamic_detail, true_shape, vertex_regions
from studiocap.simulate.motion import actor_motion
from studiocap.simulate.rig import color_responses, invert_color_response
from studiocap.simulate.session import simulate_session
from toolkit.body.model import BodyModel, BodyShape, read_body_json
from toolkit.body.skeleton import PARAM_NAMES, SEGMENT_NAMES, Skeleton, forward_kinematics, within_limits
from toolkit.rig_file import read_rig
from toolkit.mesh import read_mesh, vertex_adjacency

I = {n: i for i, n in enumerate(PARAM_NAMES)}


@pytest.fixture(scope="module")
def model() -> BodyModel:
    return BodyModel(16)


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "session"
    simulate_session(out, actor="template", n_frames=12, size=(160, 160), init_frames=4, calibration_frames=3, seed=0)
    return out


# -- actor ----------------------------------------------------------------------------


def test_true_shape_is_plausible_seeded_and_not_the_template(model):
    s = true_shape(model, rng=5)
    assert s.bone_scales.shape == (16,) and s.ffd.shape == (16, 4, 4) and s.displacements is None
    assert np.all(np.abs(s.bone_scales - 1) <= 0.08 + 1e-12) and np.abs(s.bone_scales - 1).max() > 0.01
    assert np.all(np.abs(s.ffd - 1) <= 0.12 + 1e-12) and np.abs(s.ffd - 1).max() > 0.06
    for side in ("upper_arm", "thigh", "shank", "forearm"):
        l, r = SEGMENT_NAMES.index(f"{side}_l"), SEGMENT_NAMES.index(f"{side}_r")
        assert abs(s.bone_scales[l] - s.bone_scales[r]) < 0.025
    again = true_shape(model, rng=5)
    np.testing.assert_array_equal(s.bone_scales, again.bone_scales)
    np.testing.assert_array_equal(s.ffd, again.ffd)
    assert not np.array_equal(true_shape(model, rng=6).ffd, s.ffd)
    # smooth along each curve: neighbouring controls closer than the full spread
    assert np.abs(np.diff(s.ffd, axis=2)).mean() < 0.5 * 0.24
    flat = true_shape(model, bone_scale_spread=0.0, ffd_spread=0.0, rng=1)
    np.testing.assert_array_equal(flat.bone_scales, 1.0)
    np.testing.assert_array_equal(flat.ffd, 1.0)


def test_true_shape_bad_input(model):
    with pytest.raises(TypeError, match="model must be a BodyModel"):
        true_shape("body")
    with pytest.raises(ValueError, match="bone_scale_spread must be >= 0"):
        true_shape(model, bone_scale_spread=-0.1)
    with pytest.raises(ValueError, match="must be < 0.5"):
        true_shape(model, ffd_spread=0.6)


def test_axial_coordinate_spans_each_segment(model):
    t = axial_coordinate(model)
    for s in range(16):
        ts = t[model.vertex_segment == s]
        assert ts.min() == pytest.approx(0.0, abs=1e-9) and ts.max() == pytest.approx(1.0, abs=1e-9)


def _flexed_pose(model, elbow_deg: float, knee_deg: float) -> np.ndarray:
    p = model.rest_pose(BodyShape.identity())
    for s in ("l", "r"):
        p[I[f"elbow_{s}_rx"]] = np.radians(elbow_deg)
        p[I[f"knee_{s}_rx"]] = -np.radians(knee_deg)
    return p


def test_dynamic_detail_amplitude_location_and_drivers(model):
    seg = model.vertex_segment
    upper_arm = np.isin(seg, [SEGMENT_NAMES.index("upper_arm_l"), SEGMENT_NAMES.index("upper_arm_r")])
    torso = np.isin(seg, [SEGMENT_NAMES.index(n) for n in ("pelvis", "abdomen", "thorax")])
    straight = dynamic_detail(model, _flexed_pose(model, 0, 0), time_s=0.0, ripple_m=0.0)
    np.testing.assert_array_equal(straight, 0.0)  # no flexion, no ripple: no detail
    bent = dynamic_detail(model, _flexed_pose(model, 90, 60), time_s=0.0, ripple_m=0.0)
    assert 0.005 <= bent.max() <= 0.015 and bent.min() >= 0
    assert bent[upper_arm].max() > 0.005
    assert np.all(bent[~(upper_arm | np.isin(seg, [SEGMENT_NAMES.index("thigh_l"), SEGMENT_NAMES.index("thigh_r")]))] == 0)
    half = dynamic_detail(model, _flexed_pose(model, 45, 30), time_s=0.0, ripple_m=0.0)
    np.testing.assert_allclose(half, 0.5 * bent)  # the bulge grows linearly with flexion
    # ripples: on the torso only, within the amplitude, travelling with time
    r0 = dynamic_detail(model, _flexed_pose(model, 0, 0), time_s=0.0)
    r1 = dynamic_detail(model, _flexed_pose(model, 0, 0), time_s=0.3)
    assert np.all(r0[~torso] == 0) and 0.004 < np.abs(r0).max() <= 0.008 + 1e-12
    assert np.abs(r0 - r1).max() > 0.004
    # one period later (1 / 0.7 Hz) the ripple is back
    np.testing.assert_allclose(dynamic_detail(model, _flexed_pose(model, 0, 0), time_s=1 / 0.7), r0, atol=1e-12)


def test_dynamic_detail_is_smooth_over_the_surface(model):
    d = dynamic_detail(model, _flexed_pose(model, 90, 60), time_s=0.4)
    A = vertex_adjacency(model.faces, model.n_vertices).tocoo()
    V = model.rest_vertices
    edge = np.linalg.norm(V[A.row] - V[A.col], axis=1)
    slope = np.abs(d[A.row] - d[A.col]) / np.maximum(edge, 1e-9)
    # a 8 mm ripple of wavelength 0.11 m has slopes up to about 2 pi 0.008 / 0.11 = 0.46
    assert slope.max() < 0.8


def test_dynamic_detail_bad_input(model):
    p = _flexed_pose(model, 0, 0)
    with pytest.raises(ValueError, match="pose must have shape"):
        dynamic_detail(model, p[:5], time_s=0.0)
    with pytest.raises(ValueError, match="time_s must be finite"):
        dynamic_detail(model, p, time_s=np.nan)
    with pytest.raises(ValueError, match="bulge_m must be >= 0"):
        dynamic_detail(model, p, time_s=0.0, bulge_m=-1)


def test_albedo_regions_and_pattern(model):
    reg = vertex_regions(model)
    assert set(np.unique(reg)) == set(range(len(REGIONS)))
    seg = model.vertex_segment
    V = model.rest_vertices
    head = seg == SEGMENT_NAMES.index("head")
    top = head & (V[:, 2] > V[head, 2].max() - 0.01)
    assert np.all(reg[top] == REGIONS.index("hair"))
    assert np.all(reg[np.isin(seg, [SEGMENT_NAMES.index("foot_l"), SEGMENT_NAMES.index("foot_r")])] == REGIONS.index("shoes"))
    assert np.all(reg[seg == SEGMENT_NAMES.index("hand_l")] == REGIONS.index("skin"))
    albedo = actor_albedo(model)
    # evaluate at face centres (barycentric interior points) of the thorax: plaid varies
    F = model.faces
    thorax_faces = np.flatnonzero(seg[F[:, 0]] == SEGMENT_NAMES.index("thorax"))
    pts = V[F[thorax_faces]].mean(axis=1)
    a = albedo(pts, thorax_faces)
    assert a.shape == (len(pts), 3) and a.min() >= 0 and a.max() <= 1
    assert a.std(axis=0).max() > 0.1  # mid-frequency pattern, not a flat colour
    assert np.mean(a[:, 0] > a[:, 2]) > 0.8  # red / ochre dominated
    # finer than the mesh: points inside one face get different colours
    f0 = thorax_faces[:40]
    w = np.random.default_rng(0).dirichlet([1, 1, 1], size=(len(f0), 16))
    inner = np.einsum("fkj,fjd->fkd", w, V[F[f0]]).reshape(-1, 3)
    cols = albedo(inner, np.repeat(f0, 16)).reshape(len(f0), 16, 3)
    assert (cols.std(axis=1).max(axis=1) > 0.02).any()


# -- motion ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["both", "walk", "taichi", "squat"])
def test_motion_within_limits_smooth_and_inside_the_area(kind):
    rest = np.zeros(35)
    rest[2] = 0.95
    m = actor_motion(150, rest, motion=kind, init_frames=8, clip=False, rng=3)
    assert m.poses.shape == (150, 35) and m.init_frames == list(range(8)) and m.fps == 25.0
    assert np.all([within_limits(p).all() for p in m.poses])  # designed within the joint limits
    # smooth: no parameter jumps more than 0.15 rad (or m) between frames, and no kinks
    # (the knee's swing peaks at about 26 rad/s^2, i.e. 0.041 rad per frame squared)
    step = np.diff(m.poses, axis=0)
    assert np.abs(step).max() < 0.15
    assert np.abs(np.diff(step, axis=0)).max() < 0.06
    sk = Skeleton.default()
    P = np.array([forward_kinematics(sk, p).positions for p in m.poses])
    assert np.abs(m.poses[:, :2]).max() < 1.5  # the root 0.5 m inside the 4 x 4 m capture area
    assert np.abs(P[..., :2]).max() < 1.75  # every joint 0.25 m inside it
    # the initialization pose is held exactly: rest angles, one position and heading
    init = m.poses[:8]
    np.testing.assert_array_equal(init, np.repeat(init[:1], 8, axis=0))
    np.testing.assert_array_equal(init[0, 6:], 0.0)
    assert init[0, 2] == 0.95


def test_walk_turns_and_moves_tai_chi_raises_the_arms():
    rest = np.zeros(35)
    rest[2] = 0.95
    walk = actor_motion(8 + 100, rest, motion="walk", rng=0)
    path = np.linalg.norm(np.diff(walk.poses[:, :2], axis=0), axis=1).sum()
    assert 2.5 < path < 3.3  # 0.75 m/s for 4 s, ramping up over 0.6 s
    assert np.degrees(walk.poses[-1, 5] - walk.poses[0, 5]) > 150  # a turn
    assert np.ptp(walk.poses[8:, I["hip_l_rx"]]) > np.radians(30)  # legs swing
    tai = actor_motion(8 + 100, rest, motion="taichi", rng=0)
    assert np.degrees(tai.poses[:, I["shoulder_l_rx"]].max()) > 60
    assert np.degrees(np.ptp(tai.poses[8:, I["spine_rz"]])) > 30
    assert np.linalg.norm(tai.poses[-1, :2] - tai.poses[0, :2]) < 0.1  # stays in place
    both = actor_motion(8 + 200, rest, motion="both", rng=0)
    assert np.degrees(both.poses[-1, I["shoulder_r_rx"]]) > 25  # ends in Tai Chi
    still = actor_motion(20, rest, motion="still", rng=0)
    assert still.init_frames == list(range(20)) and np.ptp(still.poses, axis=0).max() == 0


def test_motion_bad_input():
    rest = np.zeros(35)
    with pytest.raises(ValueError, match="motion must be one of"):
        actor_motion(10, rest, motion="dance")
    with pytest.raises(ValueError, match="n_frames must be >= 1"):
        actor_motion(0, rest)
    with pytest.raises(ValueError, match="rest_pose must have shape"):
        actor_motion(10, rest[:3])
    with pytest.raises(ValueError, match="walk_radius_m .* must be at most"):
        actor_motion(10, rest, walk_radius_m=1.8)
    with pytest.raises(ValueError, match="fps must be > 0"):
        actor_motion(10, rest, fps=0)
    assert actor_motion(3, rest, init_frames=8).init_frames == [0, 1, 2]  # fewer frames than init


# -- session --------------------------------------------------------------------------


def test_session_layout_passes_the_shared_checker(session, check_layout):
    for kind, d in (("take", session / "take"), ("truth", session / "truth")):
        check_layout(kind, d)


def test_session_take_has_exact_geometry_no_color_no_masks(session):
    t = Take.open(session / "take")
    assert t.frames == 12 and len(t.cameras) == 8 and t.init_frames == [0, 1, 2, 3]
    assert all(c.color_transform is None for c in t.rig)
    assert not t.has_masks() and not (session / "take" / "masks").exists()
    truth_rig = read_rig(session / "truth" / "rig.toml")
    A = color_responses(8, rng=np.random.default_rng(np.random.SeedSequence(0).spawn(6)[1]))
    for i, (c, ct) in enumerate(zip(t.rig, truth_rig)):
        np.testing.assert_allclose(c.K, ct.K)
        np.testing.assert_allclose(c.t, ct.t)
        np.testing.assert_allclose(ct.color_transform, invert_color_response(A[i]))
        assert t.background(c.name).shape == (160, 160, 3)
    assert (session / "calibration" / "board.toml").is_file()
    assert len(list((session / "calibration" / "c0").iterdir())) == 3


def test_session_truth_is_consistent(session):
    truth = session / "truth"
    poses = json.loads((truth / "poses.json").read_text())
    assert poses["format"] == "studiocap-poses/1" and poses["params"] == list(PARAM_NAMES)
    assert len(poses["frames"]) == 12 and len(poses["frames"][0]["positions"]) == 17
    model, shape = read_body_json(truth / "body.json")
    assert np.abs(shape.bone_scales - 1).max() > 0.01  # not the template
    for f in (0, 11):
        fr = poses["frames"][f]
        posed = model.evaluate(shape, np.array(fr["values"]))
        np.testing.assert_allclose(posed.joints, fr["positions"], atol=1e-9)
        plain = read_mesh(truth / "meshes_nodetail" / f"{f:06d}.ply")
        detail = read_mesh(truth / "meshes" / f"{f:06d}.ply")
        np.testing.assert_allclose(plain.V, posed.V, atol=1e-9)
        np.testing.assert_array_equal(plain.F, detail.F)
        dist = np.linalg.norm(detail.V - plain.V, axis=1)
        assert 0.003 < dist.max() <= 0.015 + 1e-9
    # the init frames stand on the floor in the rest pose
    first = np.array(poses["frames"][0]["values"])
    np.testing.assert_allclose(first[6:], 0.0)
    m0 = cv2.imread(str(truth / "masks" / "c0" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert m0.shape == (160, 160) and set(np.unique(m0)) == {0, 255}


def test_background_subtraction_reaches_iou_097_in_every_camera(session):
    t = Take.open(session / "take")
    for c in t.cameras:
        plate = t.background(c)
        for f in range(t.frames):
            truth = cv2.imread(str(session / "truth" / "masks" / c / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            m = subtract_background(t.image(c, f), plate)
            iou = (m & truth).sum() / (m | truth).sum()
            assert iou >= 0.97, (c, f, iou)


def test_session_is_reproducible_and_seed_dependent(tmp_path):
    kw = dict(n_frames=2, size=(48, 40), n_cameras=2, init_frames=1, calibration_frames=0, resolution=12)
    simulate_session(tmp_path / "a", actor="template", seed=4, **kw)
    simulate_session(tmp_path / "b", actor="template", seed=4, **kw)
    simulate_session(tmp_path / "c", actor="template", seed=5, **kw)
    a = (tmp_path / "a" / "take" / "images" / "c1" / "000001.png").read_bytes()
    assert a == (tmp_path / "b" / "take" / "images" / "c1" / "000001.png").read_bytes()
    assert a != (tmp_path / "c" / "take" / "images" / "c1" / "000001.png").read_bytes()
    assert not (tmp_path / "a" / "calibration").exists()


def test_session_rig_options(tmp_path):
    simulate_session(tmp_path / "s", actor="template", n_frames=1, size=(48, 40), n_cameras=3, init_frames=1, calibration_frames=0,
                     resolution=12, fov_deg=40.0, distortion=(0, 0, 0, 0, 0))
    rig = read_rig(tmp_path / "s" / "truth" / "rig.toml")
    assert len(rig) == 3 and all(not c.has_distortion for c in rig)
    for c in rig:  # 40 degrees across 48 px, focal jittered by 1 %
        assert c.K[0, 0] == pytest.approx(24 / np.tan(np.radians(20)), rel=0.011)
    with pytest.raises(ValueError, match="distortion must have 5 values"):
        simulate_session(tmp_path / "t", actor="template", distortion=(0.1, 0.0))


def test_session_bad_input(tmp_path):
    with pytest.raises(ValueError, match="n_frames must be >= 1"):
        simulate_session(tmp_path, actor="template", n_frames=0)
    with pytest.raises(ValueError, match="size must be at least 16x16"):
        simulate_session(tmp_path, actor="template", size=(8, 8))
    with pytest.raises(ValueError, match="motion must be one of"):
        simulate_session(tmp_path, actor="template", motion="jump")
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        simulate_session(tmp_path, actor="template", noise_sigma=-1)


# -- command line ---------------------------------------------------------------------


def test_cli_simulate_writes_a_session(tmp_path, capsys):
    out = tmp_path / "s"
    rc = main(["simulate", "--actor", "template", "--out", str(out), "--frames", "2", "--size", "48x40", "--cameras", "2",
               "--calibration-frames", "0", "--resolution", "12", "--init-frames", "1", "--seed", "3"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "frame 2/2" in cap.err and "wrote" in cap.out
    t = Take.open(out / "take")
    assert t.frames == 2 and t.cameras == ["c0", "c1"] and t.image("c0", 1).shape == (40, 48, 3)


def test_cli_simulate_user_errors_exit_2(tmp_path, capsys):
    # in this process, as the console script calls main (tests/studiocap/test_cli.py runs that)
    assert main(["simulate", "--actor", "template", "--out", str(tmp_path / "s"), "--frames", "0"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines() == ["studiocap simulate: error: --frames must lie in [1, 100000], got 0"]
    with pytest.raises(SystemExit) as exc:  # argparse's usage error
        main(["simulate", "--actor", "template", "--out", str(tmp_path / "s"), "--size", "big"])
    assert exc.value.code == 2 and "size must be WxH" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--actor", "template", "--out", str(tmp_path / "s"), "--distortion", "0.1,0"])
    assert exc.value.code == 2


def test_both_boards_write_charuco_and_chessboard_footage(tmp_path):
    import tomllib

    simulate_session(tmp_path, actor="template", n_frames=1, size=(64, 64), n_cameras=2, resolution=12, calibration_frames=2,
                     board="both")
    charuco = tomllib.loads((tmp_path / "calibration" / "board.toml").read_text())
    chess = tomllib.loads((tmp_path / "calibration_chessboard" / "board.toml").read_text())
    assert charuco["type"] == "charuco" and chess["type"] == "chessboard"
    assert len(list((tmp_path / "calibration_chessboard" / "c1").glob("*.png"))) == 2
    with pytest.raises(ValueError, match="board must be one of"):
        simulate_session(tmp_path / "x", actor="template", board="dots")
