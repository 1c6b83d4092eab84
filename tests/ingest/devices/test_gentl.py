"""Tests of ingest.devices.gentl with the sample producer shipped in the genicam wheel (viky.cti)."""

from __future__ import annotations

import os

import pytest

from ingest.devices.protocol import BackendUnavailable, Device, TriggerNotSupported, frame_id_gap

try:
    from ingest.devices.gentl import GenTLCamera, open_gentl_devices, sample_producer_path

    CTI = sample_producer_path()
    WHY = "" if os.path.isfile(CTI) else f"the sample producer {CTI} is missing"
except BackendUnavailable as exc:
    CTI, WHY = "", str(exc)

pytestmark = pytest.mark.skipif(bool(WHY), reason=f"GenTL back-end unavailable: {WHY}")


def test_sample_producer_devices_and_frames():
    devs = open_gentl_devices(CTI, size=(128, 128))
    assert [d.name for d in devs] == ["gentl0", "gentl1", "gentl2"]  # viky lists 3 devices
    with devs[0] as cam, devs[1] as other:
        assert isinstance(cam, Device) and cam.size == (128, 128) and cam.pixel_format == "RGB8"
        cam.start()
        other.start()
        frames = [cam.fetch(2.0) for _ in range(6)]
        f2 = other.fetch(2.0)
        cnt = cam.counters
        with pytest.raises(TriggerNotSupported, match="no software trigger"):
            cam.trigger()
    assert all(f.image.shape == (128, 128, 3) and f.device_timestamp_ns is None for f in frames)
    ids = [f.frame_id for f in frames]
    gaps = [frame_id_gap(a, b, "u64") for a, b in zip(ids, ids[1:])]
    assert all(g >= 1 for g in gaps) and sum(g - 1 for g in gaps) == cnt.missing
    assert cnt.completed == 6 and f2.image.shape == (128, 128, 3)


def test_mono8():
    with GenTLCamera(CTI, 2, size=(128, 100), pixel_format="Mono8") as cam:
        cam.start()
        f = cam.fetch(2.0)
    assert f.image.shape == (100, 128)


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="no such GenTL producer"):
        GenTLCamera(tmp_path / "none.cti")
    with pytest.raises(ValueError, match="no GenTL device 7"):
        GenTLCamera(CTI, 7).open()
    with pytest.raises(ValueError, match="Height"):
        GenTLCamera(CTI, 0, size=(128, 10)).open()  # below the device's minimum height
    with pytest.raises(RuntimeError, match="open the device"):
        GenTLCamera(CTI, 0).start()
