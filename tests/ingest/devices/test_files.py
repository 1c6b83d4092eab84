"""Tests of ingest.devices.files: image folders and video files as cameras."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ingest.devices.protocol import Device, EndOfStream, TriggerNotSupported
from ingest.devices.files import ImageFolderCamera, VideoFileCamera, open_folder_devices
from ingest.devices.clock import VirtualClock


def write_images(folder, n, size=(16, 12)):
    folder.mkdir(parents=True)
    for i in range(n):
        img = np.full((size[1], size[0], 3), 10 * i, np.uint8)
        img[..., 2] = 200  # red channel in BGR order: RGB must come out with R = 200
        cv2.imwrite(str(folder / f"img_{i:03d}.png"), img)


def write_video(path, n, size=(32, 16), fps=10.0):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert w.isOpened()
    for i in range(n):
        w.write(np.full((size[1], size[0], 3), 20 * i, np.uint8))
    w.release()


def test_image_folder_order_and_end(tmp_path):
    write_images(tmp_path / "c0", 3)
    cam = ImageFolderCamera(tmp_path / "c0", fps=10)
    assert isinstance(cam, Device) and len(cam) == 3
    with cam:
        assert cam.size == (16, 12) and cam.name == "c0"
        cam.start()
        frames = [cam.fetch(1.0) for _ in range(3)]
        with pytest.raises(EndOfStream, match="end of the footage after 3 frames"):
            cam.fetch(1.0)
        assert cam.try_fetch() is None
        with pytest.raises(TriggerNotSupported):
            cam.trigger()
    assert [f.frame_id for f in frames] == [0, 1, 2]
    assert [int(f.image[0, 0, 1]) for f in frames] == [0, 10, 20] and frames[0].image[0, 0, 0] == 200


def test_paced_on_virtual_clock(tmp_path):
    write_images(tmp_path / "c0", 3)
    clock = VirtualClock()
    with ImageFolderCamera(tmp_path / "c0", fps=10, pace=True, clock=clock) as cam:
        cam.start()
        a = cam.fetch(1.0)
        assert cam.try_fetch() is None  # the next frame is due at 100 ms
        with pytest.raises(TimeoutError):
            cam.fetch(0.05)
        b = cam.fetch(1.0)
    assert (a.host_timestamp_ns, b.host_timestamp_ns) == (0, 100_000_000)


def test_mis_sized_image_is_incomplete(tmp_path):
    write_images(tmp_path / "c0", 2)
    cv2.imwrite(str(tmp_path / "c0" / "img_002.png"), np.zeros((5, 5, 3), np.uint8))
    with ImageFolderCamera(tmp_path / "c0", pixel_format="Mono8") as cam:
        cam.start()
        st = [cam.fetch(1).status for _ in range(3)]
    assert st == ["complete", "complete", "incomplete"] and cam.counters.failures == 1


@pytest.mark.parametrize("reader", ["opencv", "av"])
def test_video_file(tmp_path, reader):
    if reader == "av":
        pytest.importorskip("av", reason="PyAV is not installed")
    write_video(tmp_path / "c1.avi", 4)
    cam = VideoFileCamera(tmp_path / "c1.avi", reader=reader)
    with cam:
        assert cam.size == (32, 16) and cam.fps == pytest.approx(10.0)
        cam.start()
        frames = [cam.fetch(1) for _ in range(4)]
        with pytest.raises(EndOfStream):
            cam.fetch(1)
    assert [f.frame_id for f in frames] == [0, 1, 2, 3]
    assert np.abs(frames[2].image.astype(int) - 40).max() <= 6  # MJPG is lossy
    ts = [f.device_timestamp_ns for f in frames]
    assert ts[1] - ts[0] == pytest.approx(100_000_000, abs=2_000_000)


def test_open_folder_devices(tmp_path):
    write_images(tmp_path / "a", 2)
    write_video(tmp_path / "b.avi", 2)
    (tmp_path / "notes.txt").write_text("x")
    devs = open_folder_devices(tmp_path, fps=10)
    assert [d.name for d in devs] == ["a", "b"]


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="no such image folder"):
        ImageFolderCamera(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no images"):
        ImageFolderCamera(tmp_path / "empty")
    with pytest.raises(ValueError, match="no camera folders"):
        open_folder_devices(tmp_path / "empty")
    with pytest.raises(ValueError, match="no such video file"):
        VideoFileCamera(tmp_path / "x.mp4")
    (tmp_path / "bad.mp4").write_bytes(b"not a video")
    with pytest.raises(ValueError, match="not a readable video"):
        VideoFileCamera(tmp_path / "bad.mp4", reader="opencv")


def test_folders_in_natural_order_and_frames_by_number(tmp_path):
    # c2 before c10 (text order would swap them); unpadded names matched by their number,
    # a missing number is an id gap (a drop the synchronizer records), never a shift
    for cam in ("c10", "c2"):
        (tmp_path / cam).mkdir()
    for n in (1, 2, 10, 11):
        cv2.imwrite(str(tmp_path / "c2" / f"{n}.png"), np.full((4, 4, 3), n, np.uint8))
    for n in (1, 11):
        cv2.imwrite(str(tmp_path / "c10" / f"{n}.png"), np.full((4, 4, 3), n, np.uint8))
    devs = open_folder_devices(tmp_path, fps=10, pace=False)
    assert [d.name for d in devs] == ["c2", "c10"]
    ids = {}
    for d in devs:
        with d:
            d.start()
            got = []
            while (f := d.try_fetch()) is not None:
                got.append((f.frame_id, int(f.image[0, 0, 0])))
            ids[d.name] = got
    assert ids["c2"] == [(0, 1), (1, 2), (9, 10), (10, 11)]
    assert ids["c10"] == [(0, 1), (10, 11)]
    assert devs[1].gaps == list(range(1, 10))
