"""Tests of ingest.take: the take folder reader and writer (FORMATS.md layout)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

from ingest.take import (
    SYNC_CSV_HEADER,
    TAKE_FORMAT,
    DroppedFrameError,
    Take,
    TakeError,
    TakeWriter,
    frame_file_name,
)
from toolkit.camera import Rig, look_at
from toolkit.rig_file import write_rig

W, H = 8, 6


def make_rig(n=3, size=(W, H)):
    return Rig(tuple(look_at(f"c{i}", (3 * np.cos(i), 3 * np.sin(i), 1.5), (0, 0, 1), size=size, focal_px=10.0)
                     for i in range(n)))


def pattern(frame, cam_index, h=H, w=W):
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = frame
    img[..., 1] = cam_index * 40
    img[..., 2] = np.arange(w, dtype=np.uint8)[None, :] * 10
    return img


@pytest.fixture
def rig():
    return make_rig()


@pytest.fixture
def take_dir(tmp_path, rig):
    """A 5-frame take, 3 cameras, c1 dropped frame 2, masks for c0, background for c2."""
    d = tmp_path / "take"
    with TakeWriter(d, rig, fps=25.0, init_frames=[0, 1]) as w:
        for f in range(5):
            for i, c in enumerate(rig.names):
                if (c, f) == ("c1", 2):
                    w.mark_dropped(c, f)
                else:
                    w.write_image(c, f, pattern(f, i))
            m = np.zeros((H, W), bool)
            m[1:4, 2:5] = True
            w.write_mask("c0", f, m)
        w.write_background("c2", pattern(200, 2))
        w.write_sync_rows([(f, c, 1000 * f + i, 65530 + f) for f in range(5) for i, c in enumerate(rig.names)])
        w.set_sync_summary({"max_skew_ms": 0.5})
    return d


# -- round trip and exact values -----------------------------------------------------
def test_round_trip_exact(take_dir, rig):
    t = Take.open(take_dir)
    assert t.cameras == ["c0", "c1", "c2"] and t.frames == 5 and t.fps == 25.0 and t.init_frames == [0, 1]
    assert t.rig.names == rig.names and np.allclose(t.rig["c1"].R, rig["c1"].R)
    for f in range(5):
        for i, c in enumerate(t.cameras):
            if (c, f) == ("c1", 2):
                continue
            img = t.image(c, f)
            assert img.dtype == np.uint8 and img.shape == (H, W, 3)
            np.testing.assert_array_equal(img, pattern(f, i))  # PNG is lossless, RGB order kept
    assert t.dropped() == {"c0": [], "c1": [2], "c2": []}
    assert t.complete_frames() == [0, 1, 3, 4]
    assert t.sync["dropped"] == {"c0": 0, "c1": 1, "c2": 0} and t.sync["max_skew_ms"] == 0.5
    s = t.validate()
    assert (s.cameras, s.frames, s.images, s.missing, s.masks) == (3, 5, 14, 1, 5)


def test_rgb_order_on_disk(tmp_path, rig):
    # the file must be a normal sRGB image: red in memory is red for any other tool
    with TakeWriter(tmp_path / "t", rig, fps=10) as w:
        img = np.zeros((H, W, 3), np.uint8)
        img[..., 0] = 255
        for c in rig.names:
            w.write_image(c, 0, img)
    bgr = cv2.imread(str(tmp_path / "t/images/c0/000000.png"))
    assert bgr[0, 0].tolist() == [0, 0, 255]


def test_dropped_frame_raises_clearly(take_dir):
    t = Take.open(take_dir)
    assert not t.has_image("c1", 2) and t.has_image("c1", 3)
    with pytest.raises(DroppedFrameError, match=r"c1.*dropped frame 2"):
        t.image("c1", 2)
    assert isinstance(DroppedFrameError("x"), ValueError)
    frames = dict(t.iter_frames())
    assert frames[2]["c1"] is None and frames[2]["c0"] is not None
    assert [i for i, _ in t.iter_images("c1")] == [0, 1, 3, 4]
    assert t.images(2)["c1"] is None


def test_masks_and_background(take_dir):
    t = Take.open(take_dir)
    m = t.mask("c0", 3)
    assert m.dtype == bool and m.shape == (H, W) and m.sum() == 9 and m[1, 2] and not m[0, 0]
    assert t.mask("c1", 3) is None
    assert t.background("c0") is None
    np.testing.assert_array_equal(t.background("c2"), pattern(200, 2))
    assert t.has_masks()


def test_sync_csv(take_dir):
    t = Take.open(take_dir)
    rows = t.read_sync_csv()
    assert rows[0] == (0, "c0", 0, 65530) and len(rows) == 15
    assert open(take_dir / "sync.csv").readline().strip() == ",".join(SYNC_CSV_HEADER)


def test_jpeg_and_grey(tmp_path, rig):
    with TakeWriter(tmp_path / "t", rig, fps=30, image_ext=".jpg", jpeg_quality=100) as w:
        for c in rig.names:
            w.write_image(c, 0, np.full((H, W), 77, np.uint8))  # Mono8
    t = Take.open(tmp_path / "t")
    img = t.image("c2", 0)
    assert img.shape == (H, W, 3) and np.abs(img.astype(int) - 77).max() <= 1
    assert t.image_path("c2", 0).suffix == ".jpg"


def test_frame_file_name():
    assert frame_file_name(42) == "000042.png" and frame_file_name(7, ".jpg") == "000007.jpg"
    with pytest.raises(ValueError, match="frame must be >= 0"):
        frame_file_name(-1)


# -- the writer's frame count --------------------------------------------------------
def test_frames_counts_complete_sets_only(tmp_path, rig):
    w = TakeWriter(tmp_path / "t", rig, fps=25, flush_interval_s=0.0)
    read = lambda: tomllib.loads((tmp_path / "t/take.toml").read_text())["take"]["frames"]  # noqa: E731
    assert w.frames == 0 and read() == 0
    w.write_image("c0", 0, pattern(0, 0))
    w.write_image("c1", 0, pattern(0, 1))
    assert w.frames == 0 and read() == 0
    w.write_image("c0", 1, pattern(1, 0))  # out of order across cameras
    w.write_image("c2", 0, pattern(0, 2))
    assert w.frames == 1 and read() == 1
    w.mark_dropped("c1", 1)
    w.write_image("c2", 1, pattern(1, 2))
    assert w.frames == 2 and read() == 2
    w.write_image("c0", 3, pattern(3, 0))  # frame 2 still open everywhere
    assert w.frames == 2
    w.close()
    t = Take.open(tmp_path / "t")
    # close declares everything below the highest written frame that a camera lacks dropped
    assert t.frames == 4 and t.dropped() == {"c0": [2], "c1": [1, 2, 3], "c2": [2, 3]}


def test_close_with_sync_summary_fills_dropped(tmp_path, rig):
    with TakeWriter(tmp_path / "t", rig, fps=25) as w:
        for c in ("c0", "c2"):
            w.write_image(c, 0, pattern(0, 0))
        w.set_sync_summary({"max_skew_ms": 1.0})
    t = Take.open(tmp_path / "t")
    assert t.sync["dropped"] == {"c0": 0, "c1": 1, "c2": 0}


def test_close_rejects_wrong_claimed_drops(tmp_path, rig):
    w = TakeWriter(tmp_path / "t", rig, fps=25)
    for c in rig.names:
        w.write_image(c, 0, pattern(0, 0))
    w.set_sync_summary({"dropped": {"c0": 1, "c1": 0, "c2": 0}, "max_skew_ms": 0.0})
    with pytest.raises(TakeError, match="disagrees"):
        w.close()


def test_camera_subset(tmp_path, rig):
    with TakeWriter(tmp_path / "t", rig, fps=25, cameras=["c2", "c0"]) as w:
        w.write_image("c2", 0, pattern(0, 2))
        w.write_image("c0", 0, pattern(0, 0))
    t = Take.open(tmp_path / "t")
    assert t.cameras == ["c2", "c0"] and t.rig.names == ["c2", "c0"]


def test_threaded_writes(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    rig = make_rig(4)
    with TakeWriter(tmp_path / "t", rig, fps=25, flush_interval_s=0.0) as w:
        with ThreadPoolExecutor(4) as ex:
            list(ex.map(lambda a: w.write_image(rig.names[a[1]], a[0], pattern(a[0], a[1])),
                        [(f, i) for f in range(6) for i in range(4)]))
        assert w.frames == 6
    assert Take.open(tmp_path / "t").validate().images == 24


def test_no_temp_files_left(take_dir):
    leftovers = [p for p in take_dir.rglob("*") if ".tmp" in p.name]
    assert leftovers == []


def test_check_layout_accepts(take_dir, check_layout):
    check_layout("take", take_dir)


# -- writer bad input ----------------------------------------------------------------
def test_writer_bad_input(tmp_path, rig):
    with pytest.raises(TypeError, match="rig must be"):
        TakeWriter(tmp_path / "a", "rig.toml", fps=25)
    with pytest.raises(ValueError, match="fps must be > 0"):
        TakeWriter(tmp_path / "a", rig, fps=0)
    with pytest.raises(ValueError, match="image_ext must be one of"):
        TakeWriter(tmp_path / "a", rig, fps=25, image_ext=".bmp")
    with pytest.raises(ValueError, match="cameras must be a non-empty subset"):
        TakeWriter(tmp_path / "a", rig, fps=25, cameras=["zz"])
    with pytest.raises(ValueError, match="png_compression must be <= 9"):
        TakeWriter(tmp_path / "a", rig, fps=25, png_compression=10)
    w = TakeWriter(tmp_path / "b", rig, fps=25)
    with pytest.raises(ValueError, match="cam must be one of"):
        w.write_image("c9", 0, pattern(0, 0))
    with pytest.raises(ValueError, match=r"must have shape \(6, 8, 3\) or \(6, 8\)"):
        w.write_image("c0", 0, np.zeros((6, 9, 3), np.uint8))
    with pytest.raises(TypeError, match="rgb must be uint8"):
        w.write_image("c0", 0, np.zeros((H, W, 3), np.float32))
    with pytest.raises(ValueError, match="frame must be >= 0"):
        w.write_image("c0", -1, pattern(0, 0))
    w.write_image("c0", 0, pattern(0, 0))
    with pytest.raises(ValueError, match="already written"):
        w.write_image("c0", 0, pattern(0, 0))
    with pytest.raises(ValueError, match="already written"):
        w.mark_dropped("c0", 0)
    with pytest.raises(ValueError, match=r"mask must have shape \(6, 8\)"):
        w.write_mask("c0", 0, np.zeros((5, 5), bool))
    with pytest.raises(ValueError, match="rows must be"):
        w.write_sync_rows([(0, "c0", 1)])
    with pytest.raises(TypeError, match="summary must be a mapping"):
        w.set_sync_summary([1])
    w.close()
    w.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        w.write_image("c1", 0, pattern(0, 1))
    with pytest.raises(TakeError, match="already exists"):
        TakeWriter(tmp_path / "b", rig, fps=25)
    TakeWriter(tmp_path / "b", rig, fps=25, overwrite=True).close()


def test_writer_exception_in_context_keeps_take_readable(tmp_path, rig):
    with pytest.raises(RuntimeError):
        with TakeWriter(tmp_path / "t", rig, fps=25) as w:
            for c in rig.names:
                w.write_image(c, 0, pattern(0, 0))
            w.write_image("c0", 1, pattern(1, 0))
            raise RuntimeError("camera unplugged")
    t = Take.open(tmp_path / "t")
    assert t.frames == 1


# -- reader validation ---------------------------------------------------------------
def _edit_toml(d: Path, old: str, new: str):
    p = d / "take.toml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))


def test_open_missing(tmp_path):
    with pytest.raises(TakeError, match="no such take folder"):
        Take.open(tmp_path / "nothing")
    with pytest.raises(TakeError, match="no take.toml"):
        Take.open(tmp_path)


def test_open_bad_toml(take_dir):
    (take_dir / "take.toml").write_text("[take\n")
    with pytest.raises(TakeError, match="take.toml: not valid TOML"):
        Take.open(take_dir)


@pytest.mark.parametrize(
    "old,new,match",
    [
        (f'format = "{TAKE_FORMAT}"', 'format = "studiocap-take/2"', r"version 'studiocap-take/2' is not supported"),
        (f'format = "{TAKE_FORMAT}"', 'format = "other/1"', "not a studiocap-take"),
        (f'format = "{TAKE_FORMAT}"', 'formt = "x"', "lacks the key 'format'"),
        ("fps = 25.0", "fps = -1.0", "fps must be > 0"),
        ("frames = 5", "frames = 2.5", "frames must be an integer"),
        ("frames = 5", "framez = 5", "lacks the key 'frames'"),
        ('"c1",', '"c9",', r"do not match the rig's cameras"),
        ('"c1",', '"c0",', "repeat a name"),
        ('rig = "rig.toml"', 'rig = "other.toml"', "rig file is missing"),
        ("init_frames = [", "init_frames = [-1, ", "init_frames must be a list"),
        ("fps = 25.0", "fps = true", "fps must be a number, got bool"),
        ("fps = 25.0", 'fps = "25"', "fps must be a number, got str"),
        ('rig = "rig.toml"', 'rig = "/etc/rig.toml"', "points outside the take"),
        ('rig = "rig.toml"', 'rig = "../rig.toml"', "points outside the take"),
        ('rig = "rig.toml"', 'rig = "sub/../../rig.toml"', "points outside the take"),
        ('rig = "rig.toml"', 'rig = 3', "rig must be a file name inside the take"),
        ('"c1",', '"../../c1",', r"'../../c1' is not a plain camera name"),
        ('"c1",', '"/abs",', r"'/abs' is not a plain camera name"),
    ],
)
def test_open_bad_take_toml(take_dir, old, new, match):
    _edit_toml(take_dir, old, new)
    with pytest.raises(TakeError, match=match):
        Take.open(take_dir)


def test_minor_version_accepted(take_dir):
    _edit_toml(take_dir, f'format = "{TAKE_FORMAT}"', 'format = "studiocap-take/1.3"')
    assert Take.open(take_dir).frames == 5


def test_open_bad_rig(take_dir):
    (take_dir / "rig.toml").write_text("[metadata]\nformat = 'studiocap-rig/1'\n")
    with pytest.raises(TakeError, match=r"rig.toml: no \[cam_i\] sections"):
        Take.open(take_dir)


def test_camera_folder_mismatch(take_dir):
    (take_dir / "images" / "c7").mkdir()
    with pytest.raises(TakeError, match=r"camera folders \['c7'\] are not cameras of the rig"):
        Take.open(take_dir)
    (take_dir / "images" / "c7").rmdir()
    for f in (take_dir / "images" / "c2").iterdir():
        f.unlink()
    (take_dir / "images" / "c2").rmdir()
    with pytest.raises(TakeError, match=r"no folder for the rig's camera\(s\) \['c2'\]"):
        Take.open(take_dir)


def test_unreadable_and_missized_images_lazy(take_dir):
    (take_dir / "images/c0/000001.png").write_bytes(b"not a png")
    cv2.imwrite(str(take_dir / "images/c2/000003.png"), np.zeros((H + 1, W, 3), np.uint8))
    t = Take.open(take_dir)  # lazy: opening does not read images
    assert t.image("c0", 0).shape == (H, W, 3)
    with pytest.raises(TakeError, match=r"c0/000001.png: unreadable image"):
        t.image("c0", 1)
    with pytest.raises(TakeError, match=r"c2/000003.png: size 8x7 differs from the rig's size 8x6"):
        t.image("c2", 3)
    with pytest.raises(TakeError, match=r"000001.png: unreadable.*000003.png: size"):
        t.validate()


def test_validate_sync_mismatch(take_dir):
    os.unlink(take_dir / "images/c0/000004.png")
    t = Take.open(take_dir)
    assert t.dropped()["c0"] == [4]
    with pytest.raises(TakeError, match=r"dropped.c0 = 0 but 1 frame files of c0 are missing"):
        t.validate()


def test_init_frames_beyond_the_take_or_reversed(take_dir):
    text = (take_dir / "take.toml").read_text()
    _edit_toml(take_dir, "init_frames = [", "init_frames = [9, ")
    with pytest.raises(TakeError, match=r"take.toml: \[take\] init_frames .*(increasing|beyond)"):
        Take.open(take_dir)
    import re

    for init, what in (("[7, 8]", "beyond the take's 5 frames"), ("[3, 1]", "increasing")):
        (take_dir / "take.toml").write_text(re.sub(r"init_frames = \[[^\]]*\]", f"init_frames = {init}", text, flags=re.S))
        with pytest.raises(TakeError, match=what):
            Take.open(take_dir)


def test_frames_beyond_the_files_and_links_out_of_the_take(take_dir, tmp_path):
    text = (take_dir / "take.toml").read_text()
    (take_dir / "take.toml").write_text(text.replace("frames = 5", "frames = 1000000000"))
    with pytest.raises(TakeError, match=r"take.toml: \[take\] frames = 1000000000 but the last image"):
        Take.open(take_dir)
    (take_dir / "take.toml").write_text(text)
    outside = tmp_path / "outside.png"
    img = take_dir / "images" / "c0" / "000002.png"
    outside.write_bytes(img.read_bytes())
    img.unlink()
    img.symlink_to(outside)
    t = Take.open(take_dir)
    with pytest.raises(TakeError, match=r"000002.png: a link to .*outside the take"):
        t.image("c0", 2)
    img.unlink()
    img.symlink_to(take_dir / "images" / "c0" / "000001.png")  # a link inside the take is read
    assert t.image("c0", 2).shape[2] == 3


def test_reader_bad_arguments(take_dir):
    t = Take.open(take_dir)
    with pytest.raises(ValueError, match="cam must be one of the take's cameras"):
        t.image("c9", 0)
    with pytest.raises(ValueError, match="frame must be <= 4"):
        t.image("c0", 5)
    with pytest.raises(TypeError, match="frame must be an integer"):
        t.image("c0", 1.0)


def test_files_beyond_frames_ignored(take_dir):
    # a recording killed mid-way leaves files past `frames`: they are not part of the take
    cv2.imwrite(str(take_dir / "images/c0/000009.png"), np.zeros((H, W, 3), np.uint8))
    t = Take.open(take_dir)
    assert t.frames == 5 and 9 not in t.frame_indices("c0")
    t.validate()


def test_empty_take(tmp_path, rig):
    TakeWriter(tmp_path / "t", rig, fps=25).close()
    t = Take.open(tmp_path / "t")
    assert t.frames == 0 and t.dropped() == {c: [] for c in rig.names} and list(t.iter_frames()) == []
    with pytest.raises(ValueError, match="frame must be <= -1"):
        t.image("c0", 0)


def test_plain_folder_with_rig(tmp_path, rig):
    # a take written by hand (e.g. another tool) with .jpg files and no masks
    d = tmp_path / "t"
    for i, c in enumerate(rig.names):
        (d / "images" / c).mkdir(parents=True)
        cv2.imwrite(str(d / "images" / c / "000000.jpg"), pattern(0, i))
    write_rig(rig, d / "rig.toml")
    (d / "take.toml").write_text(
        f'[take]\nformat = "{TAKE_FORMAT}"\nfps = 30\nframes = 1\ncameras = ["c0", "c1", "c2"]\n')
    t = Take.open(d)
    assert t.init_frames == [] and t.sync is None and not t.has_masks()
    assert t.validate().images == 3


def test_overwrite_removes_the_old_takes_files(take_dir, rig):
    # a drop in the new take must not show the old take's image of that frame
    with TakeWriter(take_dir, rig, fps=30, overwrite=True) as w:
        w.write_image("c0", 0, pattern(9, 0))
        w.mark_dropped("c1", 0)
        w.write_image("c2", 0, pattern(9, 2))
    t = Take.open(take_dir)
    assert t.frames == 1 and t.fps == 30 and t.dropped() == {"c0": [], "c1": [0], "c2": []}
    assert sorted(p.name for p in (take_dir / "images" / "c0").iterdir()) == ["000000.png"]
    assert t.mask("c0", 0) is None and t.background("c2") is None and t.sync is None
    assert not (take_dir / "sync.csv").exists()


def test_write_mask_into_existing_take(take_dir):
    from ingest.take import write_mask

    t = Take.open(take_dir)
    m = np.zeros((H, W), bool)
    m[0, 0] = True
    p = write_mask(t, "c2", 4, m)
    assert p == take_dir / "masks" / "c2" / "000004.png"
    back = t.mask("c2", 4)
    assert back[0, 0] and back.sum() == 1
    write_mask(t, "c2", 4, np.zeros((H, W), np.uint8))  # replaces
    assert t.mask("c2", 4).sum() == 0
    with pytest.raises(ValueError, match=r"mask must have shape \(6, 8\)"):
        write_mask(t, "c2", 0, np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="frame must be <= 4"):
        write_mask(t, "c2", 5, m)
    with pytest.raises(TypeError, match="take must be a Take"):
        write_mask(str(take_dir), "c2", 0, m)


def test_inputs_that_are_not_regular_files_are_refused(take_dir):
    # a named pipe as take.toml must be refused at once, not block the reader forever
    toml = (take_dir / "take.toml").read_bytes()
    (take_dir / "take.toml").unlink()
    os.mkfifo(take_dir / "take.toml")
    with pytest.raises(TakeError, match="take.toml: cannot read: not a regular file"):
        Take.open(take_dir)
    (take_dir / "take.toml").unlink()
    (take_dir / "take.toml").symlink_to("/dev/zero")
    with pytest.raises(TakeError, match="take.toml: cannot read: not a regular file"):
        Take.open(take_dir)
    (take_dir / "take.toml").unlink()
    (take_dir / "take.toml").write_bytes(toml)
    (take_dir / "rig.toml").unlink()
    os.mkfifo(take_dir / "rig.toml")
    with pytest.raises(TakeError, match="rig.toml: cannot read: not a regular file"):
        Take.open(take_dir)


def test_rig_camera_names_that_are_paths_are_refused(tmp_path):
    rig = Rig(tuple(look_at(n, (3.0, 0, 1.5), (0, 0, 1), size=(W, H), focal_px=10.0) for n in ("c0", "../../x")))
    with pytest.raises(ValueError, match=r"rig camera name '../../x' is not a plain camera name"):
        TakeWriter(tmp_path / "t", rig, fps=25)
    assert not (tmp_path / "t").exists() and not (tmp_path / "x").exists()


def test_sync_csv_goes_through_the_csv_module():
    from ingest.take.format import format_sync_rows, parse_sync_csv

    text = format_sync_rows([(0, "c1,999", 5, 6)], header=True)
    assert text == 'frame,cam,timestamp_ns,device_frame_id\n0,"c1,999",5,6\n'


def test_sync_csv_bad_rows_name_the_line(take_dir):
    p = take_dir / "sync.csv"
    p.write_text(p.read_text() + "1,c0,5\n2,c0,6,7\n")
    with pytest.raises(TakeError, match=r"sync.csv: line \d+ is not frame,cam,timestamp_ns,device_frame_id"):
        Take.open(take_dir).read_sync_csv()


def test_overwrite_replaces_the_take_whole(take_dir, tmp_path):
    # the old take had 3 cameras and a link to an outside folder: after the overwrite
    # with 1 camera nothing of the old take is left, and the outside file survives
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "000000.png").write_bytes(b"precious")
    (take_dir / "images" / "c1" / "000009.png").symlink_to(outside / "000000.png")
    (take_dir / "masks" / "c2").symlink_to(outside, target_is_directory=True)
    one = make_rig(1)
    with TakeWriter(take_dir, one, fps=25, overwrite=True) as w:
        w.write_image("c0", 0, pattern(1, 0))
        assert Take.open(take_dir).cameras == ["c0", "c1", "c2"]  # the old take stays until the new one is whole
    t = Take.open(take_dir)
    assert t.cameras == ["c0"] and sorted(os.listdir(take_dir / "images")) == ["c0"]
    assert not (take_dir / "masks").exists() and not (take_dir / "background").exists()
    assert (outside / "000000.png").read_bytes() == b"precious"
    assert sorted(os.listdir(tmp_path)) == ["outside", "take"]


def test_overwrite_that_fails_leaves_the_old_take(take_dir, tmp_path):
    with pytest.raises(RuntimeError, match="crash"):
        with TakeWriter(take_dir, make_rig(1), fps=25, overwrite=True) as w:
            w.write_image("c0", 0, pattern(1, 0))
            raise RuntimeError("crash")
    t = Take.open(take_dir)
    assert t.cameras == ["c0", "c1", "c2"] and t.frames == 5
    assert sorted(os.listdir(tmp_path)) == ["take"]


def test_a_cut_short_import_is_trimmed_to_its_complete_frame_sets(tmp_path, rig, check_layout):
    # an import interrupted camera by camera: c0 has 4 frames, c1 2, c2 1 (plus masks)
    from ingest.take import trim_to_complete_frames

    d = tmp_path / "take"
    w = TakeWriter(d, rig, fps=25.0, flush_interval_s=0.0)
    for i, (c, n) in enumerate(zip(rig.names, (4, 2, 1))):
        for f in range(n):
            w.write_image(c, f, pattern(f, i))
            w.write_mask(c, f, np.ones((H, W), bool))
    assert w.frames == 1 and tomllib.loads((d / "take.toml").read_text())["take"]["frames"] == 1
    assert trim_to_complete_frames(d) == 2 * (3 + 1)  # images and masks of c0 frames 1-3, c1 frame 1
    assert sorted(p.name for p in (d / "images" / "c0").iterdir()) == [frame_file_name(0)]
    assert Take.open(d).validate().images == 3
    check_layout("take", d)
    assert trim_to_complete_frames(tmp_path / "absent") == 0
