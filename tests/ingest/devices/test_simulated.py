"""Tests of ingest.devices.simulated: the simulated driver on a virtual clock (no sleeping)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ingest.devices.protocol import Device, TriggerNotSupported, frame_id_advance
from ingest.devices.simulated import (
    Faults,
    PatternSource,
    SimulatedCamera,
    SimulatedRig,
    TakeSource,
    TriggerLine,
    VirtualClock,
    decode_frame_number,
)

P = 40_000_000  # 25 fps period [ns]


def cam(**kw):
    kw.setdefault("clock", VirtualClock())
    kw.setdefault("size", (32, 16))
    kw.setdefault("latency_ns", 0)
    return SimulatedCamera("c0", **kw)


def drain(c, n, timeout_s=1.0):
    out = []
    for _ in range(n):
        with c.fetch(timeout_s) as f:
            out.append((f.frame_id, f.device_timestamp_ns, f.host_timestamp_ns, f.status, decode_frame_number(f.image)))
    return out


def test_protocol_conformance():
    assert isinstance(cam(), Device)


def test_free_run_exact_schedule():
    c = cam(first_frame_id=65534, latency_ns=1_000_000, clock_offset_ns=5)
    with c:
        c.start()
        got = drain(c, 3)
    # exposures at 0, 40, 80 ms; arrival 1 ms later; device clock = offset + t; ids wrap 65535 -> 1
    assert got == [(65534, 5, 1_000_000, "complete", 0), (65535, 5 + P, P + 1_000_000, "complete", 1),
                   (1, 5 + 2 * P, 2 * P + 1_000_000, "complete", 2)]
    assert c.clock.now_ns() == 2 * P + 1_000_000  # the virtual clock jumped, nobody slept


def test_drift_and_styles():
    c = cam(drift_ppm=100.0, frame_id_style="v4l2seq", first_frame_id=2**32 - 1)
    with c:
        c.start()
        got = drain(c, 3)
    assert [g[0] for g in got] == [2**32 - 1, 0, 1]
    assert got[2][1] == round(2 * P * (1 + 100e-6))
    c = cam(frame_id_style="u64")
    with c:
        c.start()
        assert [g[0] for g in drain(c, 2)] == [0, 1]


def test_timeout_and_try_fetch():
    c = cam(max_frames=1)
    with c:
        c.start()
        assert c.try_fetch() is not None  # exposure 0 at t = 0 has arrived (no latency)
        assert c.try_fetch() is None
        with pytest.raises(TimeoutError, match="c0: no frame within 0.5 s"):
            c.fetch(0.5)
        assert c.clock.now_ns() == 500_000_000


def test_faults_exact():
    f = Faults(drop_frames={1}, incomplete_frames={2}, duplicate_frames={3}, reorder_frames={5})
    c = cam(faults=f)
    with c:
        c.start()
        got = drain(c, 7)
    ids = [g[0] for g in got]
    first = 65400
    want = [0, 2, 3, 3, 4, 6, 5]  # 1 dropped, 3 twice, 5 after 6
    assert ids == [frame_id_advance(first, "gev16", k) for k in want]
    assert [g[4] for g in got][:2] == [0, 2]
    assert got[1][3] == "incomplete"
    assert got[6][2] > got[5][2]  # the reordered frame arrives after its successor
    cnt = c.counters  # a duplicate is one exposure: not counted twice
    assert cnt.missing == 1 and cnt.failures == 1 and cnt.completed == 5


def test_stall_burst_and_underruns():
    # a 0.2 s stall at exposure 1: exposures 1..5 arrive together at its end; with a
    # pool of 3 buffers held by the consumer, the rest are lost as underruns
    c = cam(faults=Faults(stall_frames={1}, stall_s=0.2), n_buffers=3)
    with c:
        c.start()
        f0 = c.fetch(1.0)
        held = [c.fetch(1.0), c.fetch(1.0)]
        assert all(h.host_timestamp_ns == P + 200_000_000 for h in held)
        assert c.try_fetch() is None  # pool empty: everything else that arrived was lost
        cnt = c.counters
        assert cnt.underruns >= 3 and cnt.missing == cnt.underruns
        for h in [f0, *held]:
            h.release()
        nxt = c.fetch(1.0)
        assert nxt.status == "complete"


def test_software_trigger():
    c = cam(trigger_mode="software", software_delay_ns=2_000_000)
    with c:
        c.start()
        with pytest.raises(TimeoutError):
            c.fetch(0.1)  # no trigger, no frame
        t = c.clock.now_ns()
        c.trigger()
        f = c.fetch(0.1)
        assert f.host_timestamp_ns == t + 2_000_000
    free = cam()
    with free:
        free.start()
        with pytest.raises(TriggerNotSupported, match="trigger_mode='software'"):
            free.trigger()


def test_hardware_trigger_line_pulses_all():
    clock = VirtualClock()
    line = TriggerLine(clock)
    cams = [SimulatedCamera(f"c{i}", size=(8, 8), clock=clock, trigger_mode="hardware", trigger_line=line,
                            trigger_delay_ns=1000 * (i + 1), latency_ns=0) for i in range(3)]
    for c in cams:
        c.open()
        c.start()
    clock.advance(10)
    t = line.pulse()
    frames = [c.fetch(0.01) for c in cams]
    assert [f.host_timestamp_ns - t for f in frames] == [1000, 2000, 3000]
    with pytest.raises(TimeoutError):
        cams[0].fetch(0.01)  # one pulse, one frame
    periodic = TriggerLine(clock, period_s=0.04)
    with pytest.raises(TriggerNotSupported, match="pulses by itself"):
        periodic.pulse()


def test_rig_hardware_sync_and_faults_per_camera():
    clock = VirtualClock()
    rig = SimulatedRig(3, clock=clock, size=(16, 8), rng=0, faults={"c1": Faults(drop_frames={0})})
    with rig:
        rig.start()
        f = [c.fetch(1.0) for c in rig]
    # every camera exposed on the same pulse (no jitter configured): equal times; c1 lost
    # exposure 0, so its first frame is the next pulse's
    assert f[0].host_timestamp_ns == f[2].host_timestamp_ns == f[1].host_timestamp_ns - P
    assert decode_frame_number(f[1].image) == 1
    assert rig["c1"].counters.missing == 1
    with pytest.raises(KeyError, match="no camera named 'c9'"):
        rig["c9"]


def test_pattern_source_cheap_and_decodable():
    src = PatternSource((1004, 1004), rng=1)
    img = src.image(123456)
    assert img.shape == (1004, 1004, 3) and img.dtype == np.uint8
    assert decode_frame_number(img) == 123456
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
    back = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert decode_frame_number(back) == 123456  # survives JPEG
    mono = PatternSource((40, 20), channels=1).image(5)
    assert mono.shape == (20, 40) and decode_frame_number(mono) == 5
    assert not np.array_equal(src.image(1)[20:], src.image(2)[20:])  # the texture moves


def test_take_source(tmp_path):
    from ingest.take import Take, TakeWriter
    from toolkit.camera import Rig, look_at

    rig = Rig((look_at("c0", (3, 0, 1), (0, 0, 1), size=(8, 6), focal_px=8.0),))
    with TakeWriter(tmp_path / "t", rig, fps=25) as w:
        w.write_image("c0", 0, np.full((6, 8, 3), 10, np.uint8))
        w.mark_dropped("c0", 1)
        w.write_image("c0", 2, np.full((6, 8, 3), 30, np.uint8))
    c = SimulatedCamera("c0", source=TakeSource(Take.open(tmp_path / "t"), "c0"), clock=VirtualClock())
    with c:
        c.start()
        vals = [int(c.fetch(1).image[0, 0, 0]) for _ in range(4)]
    assert vals == [10, 0, 30, 10]  # dropped frame black, looped


def test_bad_arguments():
    with pytest.raises(ValueError, match="trigger_line must be a TriggerLine"):
        cam(trigger_mode="hardware")
    with pytest.raises(ValueError, match="pixel_format must be one of"):
        cam(pixel_format="YUV422")
    with pytest.raises(ValueError, match="first_frame_id must be >= 1"):
        cam(first_frame_id=0)
    with pytest.raises(ValueError, match="faults.drop must be a probability"):
        Faults(drop=1.5)
    with pytest.raises(ValueError, match="faults.stall_s must be > 0"):
        Faults(stall_s=0)
    with pytest.raises(TypeError, match="faults must be a Faults"):
        cam(faults={"drop": 0.1})
    with pytest.raises(ValueError, match="names must be 2 distinct"):
        SimulatedRig(2, names=["a", "a"], clock=VirtualClock())
    with pytest.raises(ValueError, match="channel"):
        cam(pixel_format="Mono8", source=PatternSource((8, 8)))
    c = cam()
    with pytest.raises(RuntimeError, match="open the camera"):
        c.start()
    with c:
        with pytest.raises(RuntimeError, match="start\\(\\) the stream"):
            c.fetch(0.1)


def test_random_faults_reproducible():
    def run():
        c = SimulatedCamera("c0", size=(8, 8), clock=VirtualClock(), rng=7, faults=Faults(drop=0.3, duplicate=0.2),
                            timestamp_jitter_ns=500.0)
        with c:
            c.start()
            return [(f.frame_id, f.device_timestamp_ns) for f in (c.fetch(1).detach() for _ in range(20))]

    a, b = run(), run()
    assert a == b
    assert len({x[0] for x in a}) < 20  # some duplicates


def test_real_clock_fetch_wakes_on_trigger():
    # a consumer blocked in fetch() on the real clock must see a trigger at once, not at
    # the end of its timeout (else frames pile up and the pool underruns)
    import threading
    import time

    from ingest.devices.simulated import RealClock

    c = SimulatedCamera("c0", size=(8, 8), clock=RealClock(), trigger_mode="software", software_delay_ns=0, latency_ns=0)
    got = []
    with c:
        c.start()
        th = threading.Thread(target=lambda: got.append(c.fetch(5.0)))
        t0 = time.monotonic()
        th.start()
        time.sleep(0.05)
        c.trigger()
        th.join()
        waited = time.monotonic() - t0
    assert len(got) == 1 and waited < 2.5  # far below the 5 s timeout
