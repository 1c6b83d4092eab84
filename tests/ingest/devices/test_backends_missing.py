"""A back-end whose dependency is missing says what to install (simulated by hiding the module)."""

from __future__ import annotations

import sys

import pytest

from ingest.devices.protocol import BackendUnavailable


def test_aravis_missing(monkeypatch):
    from ingest.devices import aravis

    monkeypatch.setitem(sys.modules, "gi", None)
    with pytest.raises(BackendUnavailable, match=r"install the system packages gir1.2-aravis-0.8 .*pygobject<3.51"):
        aravis.AravisCamera("fake:X")


def test_gentl_missing(monkeypatch):
    from ingest.devices import gentl

    monkeypatch.setitem(sys.modules, "harvesters.core", None)
    with pytest.raises(BackendUnavailable, match="pip install harvesters genicam"):
        gentl.GenTLCamera("/x.cti")


def test_v4l2_missing(monkeypatch):
    from ingest.devices import v4l2

    monkeypatch.setitem(sys.modules, "linuxpy.video.device", None)
    with pytest.raises(BackendUnavailable, match=r"pip install linuxpy==0.25.0 \(or pass backend='opencv'\)"):
        v4l2.V4L2Camera("/dev/video0")
    v4l2.V4L2Camera("/dev/video0", backend="opencv")  # the fallback needs only OpenCV


def test_record_cli_reports_missing_backend(monkeypatch, tmp_path, capsys):
    from studiocap.cli import main

    monkeypatch.setitem(sys.modules, "gi", None)
    assert main(["record", "aravis:fake:X", "--out", str(tmp_path / "t"), "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    assert "Aravis is not available" in err and len(err.strip().splitlines()) == 1
