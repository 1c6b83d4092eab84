"""Tests of ingest.devices.aravis: in-process fake cameras, and the GigE Vision simulator
over loopback inside a private network namespace (never the host's network)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ingest.devices.protocol import BackendUnavailable, Device, TriggerNotSupported, frame_id_delta, frame_id_gap

ROOT = Path(__file__).resolve().parents[3]

try:
    from ingest.devices.aravis import AravisCamera, aravis_module

    aravis_module()
    HAVE_ARAVIS, WHY = True, ""
except BackendUnavailable as exc:
    HAVE_ARAVIS, WHY = False, str(exc)

pytestmark = pytest.mark.skipif(not HAVE_ARAVIS, reason=f"Aravis back-end unavailable: {WHY}")


def test_fake_camera_ids_wrap_and_counters():
    cam = AravisCamera("fake:W1", size=(64, 48), fps=400.0, pixel_format="Mono8", n_buffers=8)
    assert isinstance(cam, Device)
    with cam:
        assert cam.size == (64, 48) and cam.pixel_format == "Mono8" and cam.name == "W1"
        cam.start()
        frames = [cam.fetch(2.0) for _ in range(150)]  # the fake starts near 65400: crosses the wrap
        cnt = cam.counters
        with pytest.raises(TriggerNotSupported, match="needs trigger='software'"):
            cam.trigger()
    ids = [f.frame_id for f in frames]
    assert 65535 in ids and 1 in ids and all(1 <= i <= 65535 for i in ids)
    gaps = [frame_id_gap(a, b, "gev16") for a, b in zip(ids, ids[1:])]
    # every id gap and every underrun is counted as missing, nothing silent
    assert cnt.missing == max(sum(g - 1 for g in gaps), cnt.underruns)
    assert all(f.image.shape == (48, 64) and f.status == "complete" for f in frames)
    assert cnt.completed >= 150 and cnt.failures == 0
    # host timestamps are on the monotonic clock and increase
    hts = [f.host_timestamp_ns for f in frames]
    assert all(b >= a for a, b in zip(hts, hts[1:]))


def test_fake_camera_rgb():
    with AravisCamera("fake:W2", size=(32, 16), pixel_format="RGB8", fps=100) as cam:
        cam.start()
        f = cam.fetch(2.0)
        assert cam.try_fetch() is None or True  # may or may not have the next frame yet
    assert f.image.shape == (16, 32, 3) and f.device_timestamp_ns > 0


def test_errors():
    with pytest.raises(ValueError, match="device_id must be a non-empty string"):
        AravisCamera("")
    with pytest.raises(ValueError, match="pixel_format must be one of"):
        AravisCamera("fake:X", pixel_format="Bayer")
    with pytest.raises(ValueError, match="aravis: cannot open camera|aravis: no camera"):
        AravisCamera("No-Such-Camera-123").open()
    cam = AravisCamera("fake:X")
    with pytest.raises(RuntimeError, match="open the camera"):
        cam.start()


GV_SCRIPT = textwrap.dedent(
    r"""
    import json, subprocess, sys, time
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    subprocess.run(["ip", "addr", "add", "127.0.0.2/8", "dev", "lo"], check=True)
    from ingest.devices.aravis import aravis_module, AravisCamera
    from ingest.record import record
    from ingest.take import Take
    A = aravis_module()
    sims = [A.GvFakeCamera.new("127.0.0.1", "GV01"), A.GvFakeCamera.new("127.0.0.2", "GV02")]
    time.sleep(0.3)
    out = {}
    cam = AravisCamera("127.0.0.1", size=(64, 48), trigger="software", name="gv1")
    with cam:
        cam.start()
        try:
            cam.fetch(0.3)
            out["untriggered"] = "frame"
        except TimeoutError:
            out["untriggered"] = "timeout"
        frames = []
        for _ in range(4):
            cam.trigger()
            f = cam.fetch(2.0)
            frames.append([f.frame_id, f.device_timestamp_ns, f.host_timestamp_ns, f.status])
        out["frames"] = frames
        out["counters"] = list(cam.counters)
    devs = [AravisCamera(a, size=(64, 48), trigger="software", name=n, fps=100.0)
            for a, n in (("127.0.0.1", "gv1"), ("127.0.0.2", "gv2"))]
    r = record(devs, sys.argv[1], seconds=1.0, fps=10, software_trigger=True, by="frame_id", tolerance=0.4)
    t = Take.open(sys.argv[1])
    out["take"] = [t.frames, t.validate().images, r.written, r.sync.max_skew_ms, r.dropped]
    out["set_ids"] = r.sync.frame_ids.tolist()
    print(json.dumps(out))
    """
)


def _netns_ok() -> bool:
    if not shutil.which("unshare") or not shutil.which("ip"):
        return False
    return subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _netns_ok(), reason="cannot create a private network namespace here (unshare -n)")
def test_gige_simulator_software_trigger_in_private_netns(tmp_path):
    script = tmp_path / "gv.py"
    script.write_text(GV_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run(["unshare", "-n", sys.executable, str(script), str(tmp_path / "take")], capture_output=True,
                       text=True, timeout=90, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["untriggered"] == "timeout"  # armed for software trigger: no frame without one
    fr = out["frames"]
    assert len(fr) == 4 and all(f[3] == "complete" for f in fr)
    assert [frame_id_gap(a[0], b[0], "gev16") for a, b in zip(fr, fr[1:])] == [1, 1, 1]
    assert all(f[1] != f[2] for f in fr)  # the simulator's device clock is not the host's
    frames, images, written, skew_ms, dropped = out["take"]
    assert frames == 10 and images == written and images + sum(dropped.values()) == 20
    # each set holds the frames that answered one trigger: the id offset between the two
    # simulators is the same in every set (gv1 answered 4 triggers before the recording).
    # The skew itself (host timestamps) is up to the simulator's 40 ms tick plus host load:
    # a wall-clock figure, so not asserted.
    offsets = {frame_id_delta(row[1], row[0], "gev16") for row in out["set_ids"] if -1 not in row}
    assert len(offsets) == 1
    assert skew_ms >= 0.0
