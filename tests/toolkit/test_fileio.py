"""toolkit.fileio: atomic writes, regular-file reads, the footage scanner, the folder swap."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from toolkit.checks import check_camera_name
from toolkit.fileio import (
    align_footage,
    atomic_write,
    camera_footage,
    frame_number,
    natural_key,
    png_params,
    read_bytes,
    read_image,
    read_toml,
    replace_folder,
    scan_footage,
    scan_image_folder,
)


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write(p, "one")
    atomic_write(p, b"two")
    assert p.read_bytes() == b"two" and os.listdir(tmp_path) == ["a.txt"]
    with pytest.raises(OSError):
        atomic_write(tmp_path / "missing" / "b.txt", b"x")


def test_reads_refuse_pipes_and_devices_without_blocking(tmp_path):
    fifo = tmp_path / "rig.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="rig.toml: cannot read: not a regular file"):
        read_toml(fifo, missing="no such rig file")  # would block forever if opened for reading
    link = tmp_path / "take.toml"
    link.symlink_to("/dev/zero")
    with pytest.raises(ValueError, match="take.toml: cannot read: not a regular file"):
        read_bytes(link)
    with pytest.raises(ValueError, match="nope: no such thing"):
        read_bytes(tmp_path / "nope", missing="no such thing")
    (tmp_path / "bad.toml").write_bytes(b"x = '\xff\xfe'")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML: not UTF-8"):
        read_toml(tmp_path / "bad.toml", missing="-")


@pytest.mark.parametrize("options", [{}, {"level": 3}, {"huffman": True}, {"level": 0}])
def test_png_params_write_the_same_pixels(tmp_path, options):
    # a frame with sensor noise and a flat backdrop, colour and grey
    rng = np.random.default_rng(0)
    img = np.full((40, 56, 3), 90, np.uint8)
    img[10:30, 12:40] = rng.integers(0, 256, (20, 28, 3))
    for im in (img, img[:, :, 0]):
        ok, buf = cv2.imencode(".png", im, png_params(**options))
        assert ok
        back = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(back, im)
    path = tmp_path / "f.png"
    assert cv2.imwrite(str(path), img, png_params(**options))
    np.testing.assert_array_equal(read_image(path), img[:, :, ::-1])


def test_natural_order_and_frame_numbers():
    assert sorted(["c10", "c2", "c1", "C3"], key=natural_key) == ["c1", "c2", "C3", "c10"]
    assert [frame_number(n) for n in ("000042.png", "frame_7.jpg", "cam2_0013.tif", "plate.png")] == [42, 7, 13, None]


def _img(path, value=0):
    cv2.imwrite(str(path), np.full((4, 6, 3), value, np.uint8))


def test_scan_footage_matches_frames_by_number_and_reports_gaps(tmp_path):
    for cam in ("c10", "c2", "c1"):
        (tmp_path / cam).mkdir()
    for n in (1, 2, 10, 11):  # unpadded: text order would put 10 before 2
        _img(tmp_path / "c1" / f"{n}.png", n)
    for n in (1, 2, 11):  # frame 10 missing
        _img(tmp_path / "c2" / f"img_{n:04d}.jpg", n)
    for n in (1, 2, 10, 11):
        _img(tmp_path / "c10" / f"{n:06d}.png", n)
    (tmp_path / "c3.mp4").write_bytes(b"")
    (tmp_path / ".hidden").mkdir()
    src = scan_footage(tmp_path)
    assert list(src) == ["c1", "c2", "c3", "c10"] and src["c3"].kind == "video"
    assert [p.name for p in src["c1"].files.values()] == ["1.png", "2.png", "10.png", "11.png"]
    al = align_footage({k: v for k, v in src.items() if v.kind == "images"})
    assert al.first == 1 and len(al.frames["c2"]) == 11
    assert al.gaps["c1"] == al.gaps["c10"] == list(range(2, 9)) and al.gaps["c2"] == list(range(2, 10))
    assert al.frames["c2"][10].name == "img_0011.jpg"
    assert int(read_image(al.frames["c10"][9])[0, 0, 0]) == 10


def test_a_camera_with_two_sources_of_footage_is_refused_naming_both(tmp_path):
    (tmp_path / "c0").mkdir()
    _img(tmp_path / "c0" / "000000.png")
    (tmp_path / "c1.mp4").write_bytes(b"")
    (tmp_path / "c2").mkdir()  # a folder without images is no footage: the video is c2's
    (tmp_path / "c2.MP4").write_bytes(b"")
    assert {k: v.kind for k, v in scan_footage(tmp_path).items()} == {"c0": "images", "c1": "video", "c2": "video"}
    assert camera_footage(tmp_path, "c2").path.name == "c2.MP4" and camera_footage(tmp_path, "c9") is None
    (tmp_path / "c0.mp4").write_bytes(b"")
    both = rf"{tmp_path / 'c0'} and {tmp_path / 'c0.mp4'}: footage of camera 'c0' twice \(an image folder and a video\)"
    for scan in (lambda: scan_footage(tmp_path), lambda: camera_footage(tmp_path, "c0")):
        with pytest.raises(ValueError, match=both):
            scan()
    (tmp_path / "c0.mp4").unlink()
    (tmp_path / "c1.avi").write_bytes(b"")
    with pytest.raises(ValueError, match=r"c1.avi and .*c1.mp4: footage of camera 'c1' twice \(two videos\)"):
        scan_footage(tmp_path)


def test_scan_image_folder_refuses_ambiguous_names(tmp_path):
    _img(tmp_path / "7.png")
    _img(tmp_path / "007.png")
    with pytest.raises(ValueError, match="two images of frame 7"):
        scan_image_folder(tmp_path)
    (tmp_path / "007.png").unlink()
    _img(tmp_path / "plate.png")
    with pytest.raises(ValueError, match="plate.png: an image without a frame number"):
        scan_image_folder(tmp_path)


def test_read_image_errors_name_the_file(tmp_path):
    (tmp_path / "x.png").write_bytes(b"junk")
    with pytest.raises(ValueError, match="x.png: unreadable image"):
        read_image(tmp_path / "x.png")
    with pytest.raises(ValueError, match="y.png: no such file"):
        read_image(tmp_path / "y.png")


def _png_of_zeros(path, w, h):
    """A grey PNG of w x h zeros written by hand: a few hundred KB for hundreds of megapixels."""
    import struct
    import zlib

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    rows = zlib.compressobj(9)
    body = b"".join(rows.compress(b"\x00" + bytes(w)) for _ in range(h)) + rows.flush()
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", body) + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("w, h, match", [(20000, 100, "image width must be <= 16384"),
                                         (9000, 9000, "image 9000x9000 is 77 Mpx, more than the 64 Mpx")])
def test_an_image_too_large_is_refused_from_its_header(tmp_path, w, h, match):
    # a few hundred KB of PNG declaring 81 Mpx was decoded whole (20000 x 20000: 2.4 GB of memory)
    p = _png_of_zeros(tmp_path / "big.png", w, h)
    assert p.stat().st_size < 200_000
    with pytest.raises(ValueError, match=f"big.png: {match}"):
        read_image(p)
    assert read_image(_png_of_zeros(tmp_path / "ok.png", 64, 48)).shape == (48, 64, 3)


def test_replace_folder_never_follows_links_out(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.png").write_bytes(b"keep me")
    old = tmp_path / "take"
    (old / "images").mkdir(parents=True)
    (old / "images" / "c9").symlink_to(outside, target_is_directory=True)
    (old / "link.png").symlink_to(outside / "precious.png")
    (old / "stale.txt").write_text("old")
    r = replace_folder(old)
    (r.staging / "new.txt").write_text("new")
    assert (old / "stale.txt").exists()  # untouched until the commit
    r.commit()
    assert sorted(os.listdir(old)) == ["new.txt"]  # no stale file survives
    assert (outside / "precious.png").read_bytes() == b"keep me"
    assert sorted(os.listdir(tmp_path)) == ["outside", "take"]
    r2 = replace_folder(old)
    r2.abort()
    assert sorted(os.listdir(tmp_path)) == ["outside", "take"] and (old / "new.txt").exists()
    (tmp_path / "alias").symlink_to(old, target_is_directory=True)
    with pytest.raises(ValueError, match="alias: is a symbolic link"):
        replace_folder(tmp_path / "alias")


@pytest.mark.parametrize("name", ["c0", "cam_1", "A-2.left", "x" * 64])
def test_camera_names_accepted(name):
    assert check_camera_name(name) == name


@pytest.mark.parametrize("name", ["", ".", "..", "../../x", "/abs", "a/b", "a\\b", ".hidden", "-x", "c1,999",
                                  "a b", "x" * 65, "c\n1", "é"])
def test_camera_names_refused(name):
    with pytest.raises(ValueError, match="is not a plain camera name"):
        check_camera_name(name)
    with pytest.raises(TypeError, match="must be a string"):
        check_camera_name(3)


def test_read_rig_refuses_camera_names_that_are_paths(tmp_path):
    from toolkit.camera import look_at, Rig
    from toolkit.rig_file import RigFileError, read_rig, write_rig

    rig = Rig(tuple(look_at(n, (3.0, 0, 1.5), (0, 0, 1), size=(8, 6), focal_px=10.0) for n in ("c0", "c1")))
    write_rig(rig, tmp_path / "rig.toml")
    assert read_rig(tmp_path / "rig.toml").names == ["c0", "c1"] and os.listdir(tmp_path) == ["rig.toml"]
    text = (tmp_path / "rig.toml").read_text().replace('name = "c1"', 'name = "../../../somewhere"')
    (tmp_path / "rig.toml").write_text(text)
    with pytest.raises(RigFileError, match=r"rig.toml: \[cam_1\] name '../../../somewhere' is not a plain camera name"):
        read_rig(tmp_path / "rig.toml")


def test_calibration_folders_match_frames_by_number(tmp_path):
    from calib.detect import list_camera_sources, read_frames

    for cam, numbers in (("c10", (1, 2, 3)), ("c2", (1, 3))):
        (tmp_path / cam).mkdir()
        for n in numbers:
            _img(tmp_path / cam / f"left{n:02d}.jpg", 10 * n)
    src = list_camera_sources(tmp_path)
    assert list(src) == ["c2", "c10"]  # natural order
    assert src["c2"][1] is None and src["c2"][2].name == "left03.jpg"  # the gap stays a gap
    got = list(read_frames(src["c2"], grey=True))
    assert got[1] is None and abs(int(got[2][0, 0]) - 30) <= 2


def test_write_board_is_atomic(tmp_path):
    from calib.boards import Board, read_board, write_board

    b = Board(type="chessboard", squares_x=8, squares_y=5, square_length_m=0.03)
    write_board(b, tmp_path / "board.toml")
    assert read_board(tmp_path / "board.toml").squares_x == 8 and os.listdir(tmp_path) == ["board.toml"]


# -- one writer per output folder (issue 19) ------------------------------------------
_HOLD = """
import sys, time
from toolkit.fileio import OutputLock
lock = OutputLock(sys.argv[1]).acquire()
print("held", flush=True)
time.sleep(60)
"""


def test_output_lock_refuses_a_second_writer_and_frees_on_death(tmp_path):
    import signal
    import subprocess
    import sys

    from toolkit.fileio import OutputLock, OutputLocked

    out = tmp_path / "take"
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(OutputLocked, match=rf"take: another studiocap process \(pid {p.pid}\) is writing"):
            OutputLock(out).acquire()
    finally:
        p.send_signal(signal.SIGKILL)  # a holder that dies leaves its lock file behind
        p.wait()
    assert (tmp_path / ".take.lock").exists()
    with OutputLock(out) as lock:  # the stale lock of a dead process does not block
        with OutputLock(out):  # reentrant within a process
            pass
        assert (tmp_path / ".take.lock").read_text().strip() == str(os.getpid())
        del lock
    assert not (tmp_path / ".take.lock").exists()


def test_read_json_is_strict_and_names_the_file(tmp_path):
    from toolkit.fileio import read_json, write_json

    p = tmp_path / "a.json"
    write_json(p, {"x": float("nan"), "y": [1.0, float("inf")]})
    assert read_json(p) == {"x": None, "y": [1.0, None]}
    for text, match in ((b'{"x": NaN}', "NaN is not a number of strict JSON"), (b"[1,", "not valid JSON"),
                        (b"\xff\xfe", "not UTF-8"), (b"[1.5, 1e400]", "the number 1e400 is beyond the range of a float")):
        p.write_bytes(text)
        with pytest.raises(ValueError, match=rf"a.json: .*{match}"):
            read_json(p)
    p.write_bytes(b"[1, 2, 3]")
    with pytest.raises(ValueError, match="a.json: 9 bytes, more than the 4"):
        read_json(p, max_bytes=4)
    os.mkfifo(tmp_path / "pipe.json")
    with pytest.raises(ValueError, match="pipe.json: cannot read: not a regular file"):
        read_json(tmp_path / "pipe.json")


def test_check_ply_header_bounds_element_counts(tmp_path):
    from toolkit.fileio import check_ply_header

    p = tmp_path / "m.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n")
    assert check_ply_header(p) == {"vertex": 1}
    p.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 100000000000\nproperty float x\nend_header\n0\n")
    with pytest.raises(ValueError, match=r"m.ply: PLY header announces 100000000000 vertex elements"):
        check_ply_header(p)
    p.write_bytes(b"not a mesh")
    with pytest.raises(ValueError, match=r"m.ply: not a readable mesh file"):
        check_ply_header(p)


def test_a_video_path_that_is_a_pipe_or_a_folder_is_said_as_such(tmp_path):
    from toolkit.fileio import VideoReader

    os.mkfifo(tmp_path / "c0.mp4")
    with pytest.raises(ValueError, match="c0.mp4: cannot read: not a regular file"):
        VideoReader(tmp_path / "c0.mp4")
    (tmp_path / "c1.mp4").mkdir()
    with pytest.raises(ValueError, match="c1.mp4: cannot read: is a folder"):
        VideoReader(tmp_path / "c1.mp4")
    with pytest.raises(ValueError, match="c2.mp4: no such video file"):
        VideoReader(tmp_path / "c2.mp4")
