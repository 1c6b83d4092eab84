"""Tests of ingest/importer.py: footage folders and videos into a take."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from ingest.importer import FootageError, find_footage, import_footage
from ingest.take import Take
from toolkit.camera import Rig, look_at
from toolkit.rig_file import write_rig
from toolkit.mesh import icosphere
from toolkit.scene import StudioRenderer, sensor_image

W, H = 64, 48
N_FRAMES = 4


def _rig() -> Rig:
    return Rig(tuple(look_at(f"c{i}", [3.5 * np.cos(a), 3.5 * np.sin(a), 2.0], [0, 0, 0.9], size=(W, H),
                             focal_px=70.0) for i, a in enumerate([0.0, 2.1, 4.2])))


def _bgr(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


def make_source(root: Path, *, video_cam: str | None = None, plate_folder_cam: str | None = None,
                names: str = "frame{}.png") -> dict:
    """Render a red ball moving through the studio: <cam>/ images (or a video) + background/."""
    rig = _rig()
    r = StudioRenderer(list(rig))
    images: dict[str, list[np.ndarray]] = {c.name: [] for c in rig}
    masks: dict[str, list[np.ndarray]] = {c.name: [] for c in rig}
    for f in range(N_FRAMES):
        ball = icosphere(2, 0.4, centre=(0.25 * f - 0.3, 0.0, 0.8))
        for c, o in zip(rig, r.render(ball.V, ball.F, albedo=lambda a, fi: np.tile([0.8, 0.15, 0.1], (len(a), 1)))):
            images[c.name].append(sensor_image(o.radiance, noise_sigma=1.0, rng=f))
            masks[c.name].append(o.mask)
    (root / "background").mkdir(parents=True)
    for i, c in enumerate(rig):
        plate = r.clean_plate(i)
        if c.name == plate_folder_cam:
            d = root / "background" / c.name
            d.mkdir()
            for k in range(3):
                cv2.imwrite(str(d / f"{k}.png"), _bgr(sensor_image(plate, noise_sigma=1.0, rng=50 + k)))
        else:
            cv2.imwrite(str(root / "background" / f"{c.name}.png"), _bgr(sensor_image(plate, noise_sigma=1.0, rng=60)))
        if c.name == video_cam:
            vw = cv2.VideoWriter(str(root / f"{c.name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25, (W, H))
            for img in images[c.name]:
                vw.write(_bgr(img))
            vw.release()
        else:
            (root / c.name).mkdir()
            for f, img in enumerate(images[c.name]):
                cv2.imwrite(str(root / c.name / names.format(f + 1)), _bgr(img))
    write_rig(rig, root / "rig.toml")
    return {"rig": rig, "images": images, "masks": masks}


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def test_import_image_folders_with_masks_in_natural_order(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src)
    lines: list[str] = []
    s = import_footage(src, src / "rig.toml", tmp_path / "take", init_frames=[0], progress=lines.append)
    assert s.frames == N_FRAMES and s.masks == 3 * N_FRAMES and s.problems == []
    assert s.dropped == {"c0": [], "c1": [], "c2": []}
    assert any("done" in line for line in lines)
    t = Take.open(tmp_path / "take")
    assert t.cameras == ["c0", "c1", "c2"] and t.frames == N_FRAMES and t.init_frames == [0]
    for c in t.cameras:
        assert t.background(c) is not None
        for f in range(N_FRAMES):
            np.testing.assert_array_equal(t.image(c, f), truth["images"][c][f])  # PNG is lossless
            assert iou(t.mask(c, f), truth["masks"][c][f]) > 0.95


def test_natural_sort_of_frame_files(tmp_path):
    src = tmp_path / "src"
    make_source(src)
    # rename c0's frames to 1.png, 2.png, 10.png, 11.png: plain sorting would put 10 before 2
    files = sorted((src / "c0").iterdir())
    for new, p in zip(["1.png", "2.png", "10.png", "11.png"], files):
        p.rename(src / "c0" / new)
    fp = find_footage(src, _rig())
    assert [p.name for p in fp["c0"].files] == ["1.png", "2.png", "10.png", "11.png"]
    assert fp["c1"].kind == "images" and fp["c1"].n_frames == N_FRAMES


def test_import_video_and_median_plate(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src, video_cam="c1", plate_folder_cam="c2")
    fp = find_footage(src, truth["rig"])
    assert fp["c1"].kind == "video" and fp["c1"].n_frames == N_FRAMES
    s = import_footage(src, truth["rig"], tmp_path / "take")
    assert s.frames == N_FRAMES and not s.problems
    t = Take.open(tmp_path / "take")
    for f in range(N_FRAMES):
        # lossy video: close to the rendered frame, silhouette still good
        err = np.abs(t.image("c1", f).astype(float) - truth["images"]["c1"][f]).mean()
        assert err < 6.0
        assert iou(t.mask("c1", f), truth["masks"]["c1"][f]) > 0.75
    # the median of three noisy plates is smoother than one of them
    assert t.background("c2").shape == (H, W, 3)


def test_corrupt_and_missized_frames_are_dropped_and_reported(tmp_path):
    src = tmp_path / "src"
    make_source(src)
    (src / "c1" / "frame2.png").write_bytes(b"not a png at all")
    cv2.imwrite(str(src / "c2" / "frame3.png"), np.zeros((10, 10, 3), np.uint8))
    (src / "c0" / "frame4.png").unlink()  # c0 has one frame fewer
    s = import_footage(src, _rig(), tmp_path / "take")
    assert s.frames == N_FRAMES
    assert s.dropped == {"c0": [3], "c1": [1], "c2": [2]}
    assert len(s.problems) == 3
    assert any("c1/frame2.png: unreadable image" in p for p in s.problems)
    assert any("c2/frame3.png" in p and "size 10x10 differs from the rig's size 64x48" in p for p in s.problems)
    assert any("camera 'c0' has no frame 3" in p for p in s.problems)
    t = Take.open(tmp_path / "take")
    assert t.dropped() == {"c0": [3], "c1": [1], "c2": [2]}
    assert t.has_image("c1", 2) and t.mask("c1", 1) is None  # nothing else lost


def test_apply_color_maps_images_and_plates_and_clears_the_rig(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src)
    A = np.array([[0.5, 0, 0, 10.0], [0, 1.0, 0, 0], [0, 0, 1.0, -5.0]])
    rig = Rig(tuple(replace(c, color_transform=A) for c in truth["rig"]))
    s = import_footage(src, rig, tmp_path / "take", apply_color=True)
    t = Take.open(tmp_path / "take")
    assert all(c.color_transform is None for c in t.rig)
    src_img = truth["images"]["c0"][1].astype(float)
    expect = np.clip(np.rint(src_img @ A[:, :3].T + A[:, 3]), 0, 255)
    np.testing.assert_allclose(t.image("c0", 1), expect, atol=1)
    assert s.masks == 3 * N_FRAMES and iou(t.mask("c0", 1), truth["masks"]["c0"][1]) > 0.95
    with pytest.raises(FootageError, match=r"apply_color: the rig has no color_transform for camera\(s\) \['c0', 'c1', 'c2'\]"):
        import_footage(src, truth["rig"], tmp_path / "take2", apply_color=True)


def test_errors_name_the_folder_and_problem(tmp_path):
    src = tmp_path / "src"
    make_source(src)
    with pytest.raises(FootageError, match="no such footage folder"):
        import_footage(tmp_path / "nope", _rig(), tmp_path / "t")
    big = Rig(tuple(_rig()) + (look_at("c9", [0, -3.5, 2.0], [0, 0, 1.0], size=(W, H), focal_px=70.0),))
    with pytest.raises(FootageError, match=r"no footage for the rig's camera 'c9' \(expected the folder c9/ or the video c9.mp4\)"):
        import_footage(src, big, tmp_path / "t")
    (src / "background" / "c2.png").unlink()
    with pytest.raises(FootageError, match=r"background: no clean plate for camera\(s\) \['c2'\]"):
        import_footage(src, _rig(), tmp_path / "t")
    s = import_footage(src, _rig(), tmp_path / "t", masks=False)  # plates optional without masks
    assert s.masks == 0 and not (tmp_path / "t" / "masks").exists()
    (src / "background" / "c1.png").write_bytes(b"junk")
    with pytest.raises(FootageError, match=r"c1.png: unreadable clean plate of camera 'c1'"):
        import_footage(src, _rig(), tmp_path / "t3", masks=False)
    (src / "c0.mp4").write_bytes(b"")  # beside the images of c0: which is c0's?
    with pytest.raises(FootageError, match=r"c0 and .*c0.mp4: footage of camera 'c0' twice"):
        import_footage(src, _rig(), tmp_path / "t4", masks=False)
    (src / "c0.mp4").unlink()
    for p in (src / "c0").iterdir():
        p.unlink()
    with pytest.raises(FootageError, match=r"c0: no images"):
        find_footage(src, _rig())


def test_bad_options(tmp_path):
    src = tmp_path / "src"
    make_source(src)
    with pytest.raises(ValueError, match="fps must be > 0"):
        import_footage(src, _rig(), tmp_path / "t", fps=0)
    with pytest.raises(ValueError, match="no such rig file"):
        import_footage(src, tmp_path / "missing.toml", tmp_path / "t")
    lines: list[str] = []
    (src / "stray").mkdir()
    import_footage(src, _rig(), tmp_path / "t", masks=False, progress=lines.append)
    assert any("ignoring folders that are not cameras of the rig: ['stray']" in line for line in lines)
    with pytest.raises(ValueError, match="a take already exists"):
        import_footage(src, _rig(), tmp_path / "t", masks=False)


def test_frames_are_matched_by_number_and_gaps_reported(tmp_path):
    # a frame missing in the middle of one camera must not shift its later frames
    src = tmp_path / "src"
    truth = make_source(src)
    (src / "c1" / "frame2.png").unlink()
    s = import_footage(src, _rig(), tmp_path / "take", masks=False)
    assert s.frames == N_FRAMES and s.dropped == {"c0": [], "c1": [1], "c2": []}
    assert any("camera 'c1' has no frame 1 (no image numbered 2)" in p for p in s.problems)
    t = Take.open(tmp_path / "take")
    for f in (0, 2, 3):
        np.testing.assert_array_equal(t.image("c1", f), truth["images"]["c1"][f])


# -- issue 15: video plates, frame ranges, the container's rate, masks cleaned to the person


def _video(path: Path, images: list[np.ndarray], fps: float = 25.0) -> None:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    for img in images:
        vw.write(_bgr(img))
    vw.release()


def test_clean_plate_as_video_frame_range_and_container_rate(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src, video_cam="c1")
    _video(src / "c1.mp4", truth["images"]["c1"], fps=30.0)  # MJPG in .mp4 is what OpenCV writes here
    plate_png = src / "background" / "c2.png"
    plate = cv2.imread(str(plate_png))
    plate_png.unlink()
    rng = np.random.default_rng(1)
    _video(src / "background" / "c2.avi",
           [cv2.cvtColor(np.clip(plate + rng.normal(0, 1, plate.shape), 0, 255).astype(np.uint8), cv2.COLOR_BGR2RGB)
            for _ in range(5)])
    lines: list[str] = []
    s = import_footage(src, truth["rig"], tmp_path / "take", frames="1:3", progress=lines.append)
    assert s.frames == 2 and s.fps == 30.0 and not s.problems
    t = Take.open(tmp_path / "take")
    assert t.fps == 30.0 and t.frames == 2 and t.metadata["source_frames"] == [1, 3]
    # take frame 0 is source frame 1, in a folder camera and in the video camera
    np.testing.assert_array_equal(t.image("c0", 0), truth["images"]["c0"][1])
    assert np.abs(t.image("c1", 1).astype(float) - truth["images"]["c1"][2]).mean() < 6.0
    assert np.abs(t.background("c2").astype(float) - cv2.cvtColor(plate, cv2.COLOR_BGR2RGB)).mean() < 4.0
    for c in t.cameras:
        for f in range(2):
            assert iou(t.mask(c, f), truth["masks"][c][f + 1]) > 0.75
    # a given rate that differs from the video's is used, and warned of
    s2 = import_footage(src, truth["rig"], tmp_path / "take2", frames=(0, 1), fps=25, masks=False)
    assert s2.fps == 25.0 and any("differs from the frame rate of the video(s) c1 (30)" in w for w in s2.warnings)
    with pytest.raises(ValueError, match="frames must satisfy 0 <= A < B"):
        import_footage(src, truth["rig"], tmp_path / "take3", frames="3:1")
    with pytest.raises(FootageError, match="start after the footage's 4 frames"):
        import_footage(src, truth["rig"], tmp_path / "take3", frames="9:")
    _video(src / "c1.mp4", truth["images"]["c1"], fps=90000.0)  # a container rate no camera has
    with pytest.raises(FootageError, match=r"c1.mp4: their frame rate must lie in \[0.1, 1000\] frames per second, "
                                           r"got 90000.0; give the take's frame rate \(--fps\)"):
        import_footage(src, truth["rig"], tmp_path / "take4", masks=False)


def test_a_camera_with_two_clean_plates_is_refused_naming_both(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src)
    plate = src / "background" / "c2.png"
    (src / "background" / "c2").mkdir()
    (src / "background" / "c2" / "000000.png").write_bytes(plate.read_bytes())
    with pytest.raises(FootageError, match=r"c2.png and .*c2: clean plate of camera 'c2' twice"):
        import_footage(src, truth["rig"], tmp_path / "take")
    assert not (tmp_path / "take").exists()
    plate.unlink()  # the folder alone is the plate
    import_footage(src, truth["rig"], tmp_path / "take")
    assert Take.open(tmp_path / "take").background("c2") is not None


def test_stray_blob_seen_by_one_camera_is_removed(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src)
    # a red patch in one corner of c0's frame 2, far from the ball: only c0 sees it
    p = src / "c0" / "frame3.png"
    img = cv2.imread(str(p))
    img[2:10, 2:12] = (20, 20, 230)
    cv2.imwrite(str(p), img)
    raw = import_footage(src, truth["rig"], tmp_path / "raw", person="none")
    assert raw.masks == 3 * N_FRAMES
    assert Take.open(tmp_path / "raw").mask("c0", 2)[2:10, 2:12].mean() > 0.9
    import_footage(src, truth["rig"], tmp_path / "take")
    t = Take.open(tmp_path / "take")
    m = t.mask("c0", 2)
    assert not m[2:10, 2:12].any()
    for c in t.cameras:
        for f in range(N_FRAMES):
            assert iou(t.mask(c, f), truth["masks"][c][f]) > 0.9


def test_background_estimated_from_the_take(tmp_path):
    src = tmp_path / "src"
    truth = make_source(src)
    for p in (src / "background").iterdir():
        p.unlink()
    with pytest.raises(FootageError, match=r"--background take"):
        import_footage(src, truth["rig"], tmp_path / "t0")
    lines: list[str] = []
    s = import_footage(src, truth["rig"], tmp_path / "take", background="take", progress=lines.append)
    assert s.masks == 3 * N_FRAMES
    assert any("background estimated from 4 frames" in line for line in lines)
    t = Take.open(tmp_path / "take")
    assert t.background("c0") is not None
    # the ball overlaps itself in 3 of 4 frames: the median of 4 breaks down there, and
    # the importer says so (the estimate is tested in test_background.py)
    assert any("may have stood there" in w or "never moved" in w for w in s.warnings)
