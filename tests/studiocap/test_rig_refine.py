"""``studiocap rig refine``: a camera's principal point moved by its keypoints' constant offset,
judged on frames it was not estimated on (studiocap/rig_refine.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ingest.keypoints import COCO_NAMES, Keypoints2D, OpenPoseFolder, write_names, write_openpose_frame
from ingest.keypoints.openpose import frame_path
from ingest.take import Take, TakeWriter
from studiocap.rig_refine import refine_principal_points
from toolkit.camera import Rig, look_at
from toolkit.rig_file import read_rig

W, H, F = 160, 120, 12
SHIFT = np.array([4.0, -6.0])


@pytest.fixture(scope="module")
def take_and_kp(tmp_path_factory):
    """A 5-camera take of blank images and COCO keypoints of a moving body; c2's keypoints sit SHIFT px off."""
    root = tmp_path_factory.mktemp("refine")
    rig = Rig(tuple(look_at(f"c{i}", [3.0 * np.cos(a), 3.0 * np.sin(a), 1.5], [0, 0, 1.0], size=(W, H), focal_px=150.0)
                    for i, a in enumerate(np.linspace(0, 2 * np.pi, 5, endpoint=False))))
    with TakeWriter(root / "take", rig, fps=25) as w:
        for c in rig.names:
            for f in range(F):
                w.write_image(c, f, np.zeros((H, W, 3), np.uint8))
        w.close(frames=F)
    rng = np.random.default_rng(3)
    body = rng.uniform([-0.25, -0.15, 0.1], [0.25, 0.15, 1.8], size=(len(COCO_NAMES), 3))
    write_names(root / "kp", COCO_NAMES)
    for f in range(F):
        X = body + 0.1 * np.array([np.sin(0.5 * f), np.cos(0.4 * f), 0.0])
        for c in rig:
            uv = c.project(X) + rng.normal(0, 0.7, (len(X), 2)) + (SHIFT if c.name == "c2" else 0.0)
            write_openpose_frame(frame_path(root / "kp", c.name, f), [Keypoints2D(uv, np.full(len(uv), 0.9))])
    return root


def test_the_offset_camera_is_found_moved_and_scored_on_held_out_frames(take_and_kp):
    root = take_and_kp
    tk = Take.open(root / "take")
    res = refine_principal_points(tk, OpenPoseFolder(root / "kp"))
    assert res.fit_frames == list(range(6)) and res.check_frames == list(range(6, 12))
    np.testing.assert_allclose(res.shift_px["c2"], SHIFT, atol=1.0)
    assert all(np.hypot(*res.shift_px[c]) < 1.5 for c in ("c0", "c1", "c3", "c4"))
    assert res.rms_after_px["c2"] < 0.6 * res.rms_before_px["c2"]
    np.testing.assert_allclose(res.rig["c2"].K[:2, 2], tk.rig["c2"].K[:2, 2] + res.shift_px["c2"], atol=1e-3)
    assert res.rig.metadata["principal_point_shift_px"]["c2"] == list(res.shift_px["c2"])


def test_the_command_writes_the_refined_rig_and_refuses_two_cameras(take_and_kp, tmp_path, capsys):
    from studiocap.cli import main

    root = take_and_kp
    out = tmp_path / "refined.toml"
    assert main(["rig", "refine", str(root / "take"), "--keypoints", str(root / "kp"), "--out", str(out),
                 "--fit-frames", "0:8", "--check-frames", "8:12"]) == 0
    said = capsys.readouterr().out
    assert "frames 0-7" in said and "frames 8-11" in said and "c2: shifted (+4" in said
    assert np.hypot(*(read_rig(out)["c2"].K[:2, 2] - Take.open(root / "take").rig["c2"].K[:2, 2] - SHIFT)) < 1.0
    two = Take.open(root / "take")
    two.rig = Rig(tuple(two.rig)[:2])
    with pytest.raises(ValueError, match="needs 3 or more cameras"):
        refine_principal_points(two, OpenPoseFolder(root / "kp"))
    with pytest.raises(ValueError, match="within the take's 12 frames"):
        refine_principal_points(Take.open(root / "take"), OpenPoseFolder(root / "kp"), fit_frames=[20])


def test_convert_takes_the_image_sizes_from_the_footage_and_says_which_changed(tmp_path, capsys):
    import cv2

    from studiocap.cli import main
    from toolkit.rig_file import write_rig

    rig = Rig(tuple(look_at(f"c{i}", [3.0, 0.5 * i, 1.5], [0, 0, 1.0], size=(W, H), focal_px=150.0) for i in range(2)))
    write_rig(rig, tmp_path / "rig.toml")
    (tmp_path / "src" / "c0").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "src" / "c0" / "0.png"), np.zeros((H, W - 8, 3), np.uint8))
    vw = cv2.VideoWriter(str(tmp_path / "src" / "c1.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25, (W, H))
    vw.write(np.zeros((H, W, 3), np.uint8))
    vw.release()
    assert main(["rig", "convert", str(tmp_path / "rig.toml"), str(tmp_path / "new.toml"),
                 "--sizes-from", str(tmp_path / "src")]) == 0
    err = capsys.readouterr().err
    assert f"camera c0: image size {W}x{H} -> {W - 8}x{H}" in err and "camera c1" not in err
    new = read_rig(tmp_path / "new.toml")
    assert new["c0"].size == (W - 8, H) and new["c1"].size == (W, H)
    np.testing.assert_array_equal(new["c0"].K, rig["c0"].K)
    (tmp_path / "src" / "c0" / "0.png").unlink()
    assert main(["rig", "convert", str(tmp_path / "rig.toml"), str(tmp_path / "n2.toml"),
                 "--sizes-from", str(tmp_path / "src")]) == 2
    assert "no footage for camera 'c0'" in capsys.readouterr().err


def test_the_example_checks_sync_and_writes_the_refined_rig(take_and_kp, tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "sync_and_refine.py"
    spec = importlib.util.spec_from_file_location("sync_and_refine", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    root = take_and_kp
    assert mod.main([str(root / "take"), str(root / "kp"), "--out", str(tmp_path / "rig.toml")]) == 0
    out = capsys.readouterr().out
    assert "sync not checked" in out and "c2: principal point moved by (" in out  # 12 frames: too few for sync
    assert read_rig(tmp_path / "rig.toml")["c2"].K[0, 2] > Take.open(root / "take").rig["c2"].K[0, 2] + 3
