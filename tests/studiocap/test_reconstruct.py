"""Tests of studiocap.reconstruct and the ``studiocap reconstruct`` command on a tiny synthetic take."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from ingest.take import Take, TakeWriter
from studiocap.cli import main
from studiocap.overlays import AGREE_RGB, IMAGE_ONLY_RGB, MODEL_ONLY_RGB, silhouette_overlay
from studiocap.reconstruct import FitConfig, reconstruct_take
from studiocap.silhouettes import frame_silhouettes
from studiocap.simulate.rig import studio_rig
from toolkit.body.model import BodyModel, BodyShape, read_body_json
from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES
from toolkit.fit.spatio_temporal import SpatioTemporalBudgets
from toolkit.render import rasterize_silhouette

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[2]
# small budgets throughout, the spatio-temporal stage's inner fits too (the tests check what
# is written and how the stages fit together, not the pipeline's accuracy)
TINY = FitConfig(resolution=12, fit_px=96, coarse_levels=1, n_init_frames=1, skeleton_iterations=1, k=2,
                 stc_iterations=1, pose_evals=25, ffd_evals=20, final_sweeps=1,
                 spatio_temporal_budgets=SpatioTemporalBudgets(scale_evals=10, offset_evals=10, surface_rounds=1,
                                                               pose_evals=15, pose_sweeps=1))


def write_take(path, *, n=3, size=96, masks=True, background=True, drop=None, full_mask=None):
    rig = studio_rig(size=(size, size))
    model = BodyModel(resolution=12)
    shape = BodyShape.identity(model)
    shape = shape._replace(bone_scales=np.full(16, 1.03))
    rest = model.rest_pose(shape)
    poses = []
    with TakeWriter(path, rig, fps=25.0, init_frames=[0, 1]) as w:
        for i in range(n):
            p = rest.copy()
            p[0:2] = 0.2, -0.1
            p[5] = 0.4
            p[PARAM_NAMES.index("elbow_l_rx")] = 0.2 * max(0, i - 1)
            poses.append(p)
            V = model.evaluate(shape, p).V
            for c in rig:
                if drop == (c.name, i):
                    w.mark_dropped(c.name, i)
                    continue
                m = rasterize_silhouette(V, model.faces, c)
                w.write_image(c.name, i, np.where(m[..., None], 200, 30).astype(np.uint8).repeat(3, axis=2))
                if masks:
                    w.write_mask(c.name, i, np.ones_like(m) if c.name == full_mask else m)
        if background:
            for c in rig:
                w.write_background(c.name, np.full((size, size, 3), 30, np.uint8))
    return model, shape, np.array(poses)


@pytest.fixture(scope="module")
def tiny_take(tmp_path_factory):
    d = tmp_path_factory.mktemp("take") / "take"
    model, shape, poses = write_take(d)
    return d, model, shape, poses


@pytest.fixture(scope="module")
def tiny_output(tiny_reconstruction):
    """The refined reconstruction of a 3-frame take without masks (background subtraction)
    that tests/conftest.py builds once (``tiny_reconstruction``; shared with test_resume.py)."""
    d, res, lines, calls, poses = tiny_reconstruction
    return d / "out", res, lines, calls, poses


def test_output_passes_the_layout_check(tiny_output, check_layout):
    assert "0 problems" in check_layout("output", tiny_output[0])


def test_output_contents(tiny_output):
    out, res, lines, _, true_poses = tiny_output
    poses = json.loads((out / "poses.json").read_text())
    assert poses["format"] == "studiocap-poses/1"
    assert poses["params"] == list(PARAM_NAMES) and poses["joints"] == list(JOINT_NAMES)
    assert [f["frame"] for f in poses["frames"]] == [0, 1, 2]
    for f in poses["frames"]:
        assert len(f["values"]) == 35 and np.array(f["positions"]).shape == (17, 3)
    # The actor is found where it stands (1 px is about 9 cm in these 96 px images).
    root = np.array([f["values"][:2] for f in poses["frames"]])
    assert np.abs(root - true_poses[:, :2]).max() < 0.06
    report = json.loads((out / "report.json").read_text())
    assert report["format"] == "studiocap-report/1"
    assert set(report["timings_s"]) >= {"silhouettes", "init", "skeleton_adaptation", "pose_tracking", "stc",
                                        "pose_final", "refine"}
    assert report["refined"] is True and report["meshes_note"] is None
    assert set(report["timings_cpu_s"]) == set(report["timings_s"])
    assert all(v >= 0 for v in report["timings_cpu_s"].values())
    for row in report["frames"]:
        assert set(row["silhouette_iou"]) == {f"c{i}" for i in range(8)}
        assert all(0.6 < v <= 1.0 for v in row["silhouette_iou"].values())
        assert all(isinstance(v, int) and v >= 0 for v in row["silhouette_xor_px"].values())
    # The refinement wrote its own meshes, same topology as the STC ones.
    from toolkit.mesh import read_mesh

    for f in range(3):
        Vr, Fr = read_mesh(out / "meshes" / f"{f:06d}.ply")[:2]
        Vs, Fs = read_mesh(out / "meshes_stc" / f"{f:06d}.ply")[:2]
        assert Vr.shape == Vs.shape and np.array_equal(Fr, Fs)
        assert np.abs(Vr - Vs).max() < 0.05
    m2, shape = read_body_json(out / "body.json")
    assert m2.n_vertices == BodyModel(12).n_vertices
    np.testing.assert_allclose(shape.bone_scales, res.shape.bone_scales)
    assert (out / "overlays" / "c0" / "000002.png").is_file()
    assert any("init:" in l for l in lines) and any("key frames" in l for l in lines)
    assert set(res.mean_iou) == {f"c{i}" for i in range(8)}


def test_frame_range_and_background_subtraction(frame_range_run):
    take, out, _ = frame_range_run
    names, masks = frame_silhouettes(Take.open(take), 1)
    assert "c3" not in names and len(names) == 7 and masks[0].any()
    poses = json.loads((out / "poses.json").read_text())
    assert [f["frame"] for f in poses["frames"]] == [1]
    assert sorted(p.name for p in (out / "meshes_stc").iterdir()) == ["000001.ply"]
    rep = json.loads((out / "report.json").read_text())
    assert [row["frame"] for row in rep["frames"]] == [1]
    assert "c3" not in rep["frames"][0]["silhouette_iou"] and "c2" in rep["frames"][0]["silhouette_iou"]


def test_silhouettes_are_extracted_once_per_frame(tiny_output):
    # Background subtraction (no masks in the take) runs once per frame however many
    # stages read the frame; its time is the 'silhouettes' stage, not the others'.
    out, _, _, calls, _ = tiny_output
    assert sorted(calls) == [0, 1, 2]
    rep = json.loads((out / "report.json").read_text())
    assert rep["timings_s"]["silhouettes"] > 0


@dataclasses.dataclass(frozen=True)
class _QuickDefaults(FitConfig):
    """The command's FitConfig with TINY's evaluation budgets as defaults (the flags the
    command line sets still override them): the CLI test checks the wiring, not the fit."""

    coarse_levels: int = TINY.coarse_levels
    n_init_frames: int = TINY.n_init_frames
    pose_evals: int = TINY.pose_evals
    ffd_evals: int = TINY.ffd_evals
    final_sweeps: int = TINY.final_sweeps


@pytest.fixture(scope="module")
def frame_range_run(tmp_path_factory, tiny_reconstruction):
    """``studiocap reconstruct --frames 1:2 --no-refine`` (TINY's budgets) on a 2-frame take
    without masks (background subtraction) whose camera c3 dropped frame 1: one fit read by
    the tests of the command line, of the frame range and of a shorter rerun. Its output
    folder first holds a copy of an earlier, longer run's output (the 3 frames of
    ``tiny_reconstruction``). Returns ``(take, out, stdout)``."""
    import contextlib
    import io
    import shutil

    import studiocap.reconstruct

    root = tmp_path_factory.mktemp("frame_range")
    take, out = root / "take", root / "cli"
    write_take(take, n=2, masks=False, drop=("c3", 1))
    shutil.copytree(tiny_reconstruction[0] / "out", out)  # meshes/ and meshes_stc/ of frames 0-2
    assert len(list((out / "meshes").glob("*.ply"))) == len(list((out / "meshes_stc").glob("*.ply"))) == 3
    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setattr(studiocap.reconstruct, "FitConfig", _QuickDefaults)
        rc = main(["reconstruct", str(take), "--out", str(out), "--frames", "1:2", "--no-refine", "--quiet",
                   "--resolution", "12", "--fit-px", "96", "--key-frames", "1", "--skeleton-iterations", "1",
                   "--stc-iterations", "1"])
    assert rc == 0
    return take, out, buf.getvalue()


def test_command_line(frame_range_run):
    _, out, stdout = frame_range_run
    assert "wrote 1 frame to" in stdout
    # --no-refine: meshes/ holds the STC meshes, and the report says so.
    assert (out / "meshes" / "000001.ply").read_bytes() == (out / "meshes_stc" / "000001.ply").read_bytes()
    rep = json.loads((out / "report.json").read_text())
    assert rep["refined"] is False and "STC" in rep["meshes_note"]


def test_a_shorter_rerun_leaves_no_stale_meshes(frame_range_run):
    # the output folder held the meshes of frames 0-2 of an earlier run (frame_range_run);
    # a run of frame 1 alone leaves only its own meshes there
    _, out, _ = frame_range_run
    assert sorted(p.name for p in (out / "meshes").glob("*.ply")) == ["000001.ply"]
    assert sorted(p.name for p in (out / "meshes_stc").glob("*.ply")) == ["000001.ply"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--frames", "5:9"], "select no frame"),
        (["--resolution", "0"], "--resolution must be >= 1"),
    ],
)
def test_command_line_errors(tiny_take, tmp_path, capsys, argv, message):
    rc = main(["reconstruct", str(tiny_take[0]), "--out", str(tmp_path / "x"), "--no-refine", *argv])
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_missing_take_and_missing_silhouettes(tmp_path, capsys):
    assert main(["reconstruct", str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--no-refine"]) == 2
    assert "no such take" in capsys.readouterr().err
    take = tmp_path / "bare"
    write_take(take, n=2, masks=False, background=False)
    with pytest.raises(ValueError, match="has no mask and the take has no background"):
        reconstruct_take(take, tmp_path / "o2", refine=False, config=TINY, progress=None)


def test_config_is_checked(tiny_take, tmp_path):
    with pytest.raises(TypeError, match="config must be a FitConfig"):
        reconstruct_take(tiny_take[0], tmp_path / "o", refine=False, config={"k": 1})


def test_default_config_leaves_the_spatio_temporal_budgets_to_the_inner_fits():
    # the pipeline's own budgets (the README figures) are the inner functions' defaults;
    # only small configs like TINY set them
    assert dataclasses.asdict(FitConfig().spatio_temporal_budgets) == dict.fromkeys(
        ("scale_evals", "offset_evals", "surface_rounds", "pose_evals", "pose_sweeps"))


def test_report_is_strict_json(tmp_path):
    from studiocap.fit_report import write_report

    path = tmp_path / "r.json"
    write_report(path, {"a": float("inf"), "b": [float("nan"), 1.5, np.int64(2)], "c": (np.float32(0.25),)})
    text = path.read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text) == {"a": None, "b": [None, 1.5, 2], "c": [0.25]}


def test_report_json_has_no_nan_or_infinity(tiny_output):
    text = (tiny_output[0] / "report.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"report.json holds {c}"))
    assert json.loads(text)["config"] == dataclasses.asdict(TINY)


def test_overlay_colors_hand_worked():
    model = np.zeros((2, 3), bool)
    image = np.zeros((2, 3), bool)
    model[0, 0] = image[0, 0] = True   # agree
    model[0, 1] = True                 # model only
    image[1, 2] = True                 # image only
    pic = silhouette_overlay(np.full((2, 3, 3), 100, np.uint8), model, image)
    assert tuple(pic[0, 1]) == MODEL_ONLY_RGB
    assert tuple(pic[1, 2]) == IMAGE_ONLY_RGB
    assert tuple(pic[1, 0]) == (60, 60, 60)  # background dimmed to 60 %
    # Agreement: 55 % of the dimmed image plus 45 % of the tint, rounded.
    expect = [int(0.55 * 60 + 0.45 * c + 0.5) for c in AGREE_RGB]
    assert np.abs(pic[0, 0].astype(int) - expect).max() <= 1
    assert silhouette_overlay(None, model, image)[1, 0].tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match="image_mask must have shape"):
        silhouette_overlay(None, model, np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="image must be"):
        silhouette_overlay(np.zeros((2, 3), np.uint8), model, image)


def test_silhouette_cache_drops_the_least_recently_used_beyond_its_budget(tmp_path, monkeypatch):
    import studiocap.silhouettes as rec

    take = tmp_path / "take"
    write_take(take, n=3, masks=True)
    calls = []
    real = rec.frame_silhouettes
    monkeypatch.setattr(rec, "frame_silhouettes", lambda tk, f: calls.append(f) or real(tk, f))
    per_frame = 8 * (96 * 96 // 8)  # bytes of one frame's packed masks
    cache = rec.SilhouetteCache(Take.open(take), max_bytes=2 * per_frame)
    for f in (0, 1, 0, 2, 0, 1):
        names, masks = cache(f)
        assert len(names) == 8 and masks[0].dtype == bool and masks[0].shape == (96, 96)
    # 0 stays (used again before 2 arrived); 1 was dropped for 2, then read again.
    assert calls == [0, 1, 2, 1]
    np.testing.assert_array_equal(cache(2)[1][3], real(Take.open(take), 2)[1][3])


def test_a_camera_whose_masks_are_all_foreground_is_left_out(tmp_path):
    write_take(tmp_path / "take", n=2, full_mask="c5")  # a dead camera, or a wrong clean plate
    lines: list[str] = []
    res = reconstruct_take(tmp_path / "take", tmp_path / "out", refine=True, config=TINY, progress=lines.append)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["cameras_left_out"] == ["c5"]
    assert any("camera(s) c5 left out of the fit and the refinement" in w for w in report["warnings"])
    assert "c5" not in res.mean_iou and min(res.mean_iou.values()) > 0.8
    assert all("c5" not in row["silhouette_iou"] for row in report["frames"])
