"""Folder calibration helpers: frames matched by a timestamps file."""

from __future__ import annotations

import numpy as np
import pytest

from calib.detect import CameraDetections, Detection
from calib.pipeline import align_by_timestamps, read_timestamps

D = Detection(np.arange(6), np.zeros((6, 2)), False)


def test_frames_matched_by_sync_index(tmp_path):
    f = tmp_path / "timestamps.csv"
    # camera 1 started one instant late and its rows are out of time order
    f.write_text("sync_index,cam_id,frame_time\n10,0,1.0\n11,0,2.0\n12,0,3.0\n12,1,3.01\n11,1,2.01\n")
    sync = read_timestamps(f, ["cam_0", "cam_1"])
    np.testing.assert_array_equal(sync["cam_1"], [11, 12])
    dets = [CameraDetections("cam_0", (8, 8), [D, None, D]), CameraDetections("cam_1", (8, 8), [None, D])]
    out, back = align_by_timestamps(dets, sync, f)
    assert [d is not None for d in out[1].frames] == [False, False, True]
    assert back["cam_1"] == {1: 0, 2: 1}


def test_bad_timestamps_files(tmp_path):
    f = tmp_path / "timestamps.csv"
    f.write_text("frame,cam\n1,2\n")
    with pytest.raises(ValueError, match="sync_index,cam_id,frame_time"):
        read_timestamps(f, ["c0"])
    f.write_text("sync_index,cam_id,frame_time\n1,0,x\n")
    with pytest.raises(ValueError, match="line 2"):
        read_timestamps(f, ["c0"])
    f.write_text("sync_index,cam_id,frame_time\n1,0,1.0\n")
    dets = [CameraDetections("c0", (8, 8), [D, D])]
    with pytest.raises(ValueError, match="1 rows for camera c0, its footage has 2 frames"):
        align_by_timestamps(dets, read_timestamps(f, ["c0"]), f)
    with pytest.raises(ValueError, match="no rows for camera"):
        align_by_timestamps([CameraDetections("zz", (8, 8), [D])], {}, f)


@pytest.mark.parametrize("body, match", [
    (b"1,0,nan\n", "line 2: frame_time must be finite"),
    (b"-3,0,1.0\n", "line 2: frame_time must be finite and sync_index a whole number"),
    (b"1,0\n", "line 2: needs a sync_index, a cam_id and a frame_time"),
    (b"1,0,1.0\n2,\xff\xfe,2.0\n", "not UTF-8 text"),
])
def test_timestamps_values_are_checked(tmp_path, body, match):
    # a short row raised AttributeError and non-UTF-8 bytes UnicodeDecodeError (found by fuzzing)
    f = tmp_path / "timestamps.csv"
    f.write_bytes(b"sync_index,cam_id,frame_time\n" + body)
    with pytest.raises(ValueError, match=f"timestamps.csv: .*{match}"):
        read_timestamps(f, ["cam_0"])


def test_a_pipe_named_timestamps_csv_is_refused_not_waited_on(tmp_path):
    import os

    os.mkfifo(tmp_path / "timestamps.csv")
    with pytest.raises(ValueError, match="timestamps.csv: .*not a regular file"):
        read_timestamps(tmp_path / "timestamps.csv", ["cam_0"])
