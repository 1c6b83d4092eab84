"""Tests of ingest.record: recording simulated (and fake Aravis) cameras into takes.

The simulated rigs run on a virtual clock (the recorder polls them and moves the clock),
so no test sleeps or depends on the machine's speed; a slow writer is one that moves the
virtual clock while it writes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ingest.devices.clock import VirtualClock
from ingest.devices.simulated import Faults, SimulatedRig, decode_frame_number
from ingest.record import open_source, parse_source, placeholder_rig, record
from ingest.take import Take, TakeWriter
from toolkit.rig_file import read_rig, write_rig

ROOT = Path(__file__).resolve().parents[2]
FPS = 50.0
SIZE = (48, 32)


def sim_rig(n=3, **kw):
    kw.setdefault("trigger_jitter_ns", 1000.0)
    kw.setdefault("clock", VirtualClock(10**12))
    return SimulatedRig(n, size=SIZE, fps=FPS, rng=1, **kw)


def test_record_sim_take_is_consistent(tmp_path, check_layout):
    out = tmp_path / "take"
    reports = []
    r = record(sim_rig().cameras, out, seconds=0.4, fps=FPS, progress=reports.append, image_ext=".png")
    assert r.frames == 20 and r.overflow == 0
    t = Take.open(out)
    assert t.frames == 20 and t.cameras == ["c0", "c1", "c2"] and t.rig.metadata.get("placeholder") is True
    s = t.validate()
    assert s.images == r.written and s.missing == sum(r.dropped.values())
    assert t.sync["complete"] is True and t.sync["dropped"] == r.dropped
    # one exposure per set: every camera of a set shows the same exposure number (hardware trigger)
    for k, imgs in t.iter_frames():
        nums = {decode_frame_number(im) for im in imgs.values() if im is not None}
        assert len(nums) == 1
    rows = t.read_sync_csv()
    assert len(rows) == r.written and all(0 <= row[0] < 20 for row in rows)
    assert (out / "sync.png").is_file()
    assert reports and reports[-1].complete_sets == 20
    check_layout("take", out)


def test_injected_drops_are_all_recorded(tmp_path, check_layout):
    faults = {"c0": Faults(drop_frames={2, 5}), "c1": Faults(incomplete_frames={3}), "c2": Faults(duplicate_frames={4})}
    out = tmp_path / "take"
    r = record(sim_rig(faults=faults).cameras, out, seconds=0.4, fps=FPS)
    t = Take.open(out)
    d = t.dropped()
    # the device faults hit exposures 2, 5 (c0) and 3 (c1); the sets follow the exposures
    assert {2, 5} <= set(d["c0"]) and 3 in d["c1"]
    assert r.incomplete == 1 and r.rejected.get("duplicate") == 1
    if r.overflow == 0:  # (a starved machine may add recorder drops: those are counted apart)
        # every set a camera lacks is a loss its device reported (drops, underruns) or the incomplete frame
        assert {c: len(v) for c, v in d.items()} == {c: r.counters[c].missing + (c == "c1") for c in d}
    assert t.sync["dropped"] == {c: len(v) for c, v in d.items()}
    assert t.sync["duplicates"]["c2"] == 1
    check_layout("take", out)


def _slow_record(monkeypatch, out, *, n_writers=1, switch_s=None):
    """Record 0.4 s of 3 cameras with a writer far slower than 3 cameras x 50 fps (30 ms of
    virtual time per image); ``switch_s``: the interpreter's thread switch interval meanwhile."""
    slow = TakeWriter.write_image
    rig = sim_rig()

    def write_slowly(self, cam, frame, rgb):
        rig.clock.sleep(0.03)
        return slow(self, cam, frame, rgb)

    monkeypatch.setattr(TakeWriter, "write_image", write_slowly)
    if switch_s is not None:
        old = sys.getswitchinterval()
        sys.setswitchinterval(switch_s)
    try:
        return record(rig.cameras, out, seconds=0.4, fps=FPS, n_writers=n_writers, queue_frames=2)
    finally:
        if switch_s is not None:
            sys.setswitchinterval(old)


def test_back_pressure_drops_are_recorded(tmp_path, monkeypatch, check_layout):
    out = tmp_path / "take"
    r = _slow_record(monkeypatch, out)
    assert r.overflow > 0 and r.peak_queue <= 2
    t = Take.open(out)
    missing = sum(len(v) for v in t.dropped().values())
    assert missing == sum(t.sync["dropped"].values()) == sum(r.dropped.values()) >= r.overflow
    assert t.validate().images == r.written
    # overload sheds whole sets: what is kept is complete (a set whose frames were all
    # written before the overload is the only other kind)
    d = t.dropped()
    partial = [k for k in range(t.frames) if 0 < sum(k in d[c] for c in d) < len(d)]
    hit = t.frames - len(t.complete_frames())
    assert hit > 0 and len(partial) <= max(2, hit // 4)  # without shedding nearly all would be partial
    check_layout("take", out)


def test_back_pressure_on_virtual_time_does_not_depend_on_thread_scheduling(tmp_path, monkeypatch):
    # the writers write only while the recorder waits for them: the same take whatever
    # the threads' interleaving (a switch interval of 1 us or 50 ms, one or two writers)
    got = []
    for i, (switch_s, n_writers) in enumerate(((1e-6, 1), (0.05, 1), (1e-6, 2))):
        r = _slow_record(monkeypatch, tmp_path / f"t{i}", n_writers=n_writers, switch_s=switch_s)
        t = Take.open(tmp_path / f"t{i}")
        got.append((r.overflow, r.written, r.dropped, t.complete_frames()))
    assert got[0][0] > 0 and got[0][1] > 0
    assert got[1] == got[0] and got[2] == got[0]


def test_overload_without_set_shedding_drops_single_frames(tmp_path, monkeypatch):
    slow = TakeWriter.write_image
    rig = sim_rig()
    monkeypatch.setattr(TakeWriter, "write_image", lambda self, *a: (rig.clock.sleep(0.03), slow(self, *a))[1])
    r = record(rig.cameras, tmp_path / "t", seconds=0.4, fps=FPS, n_writers=1, queue_frames=2, shed_sets=False,
               plot=False)
    t = Take.open(tmp_path / "t")
    assert r.overflow > 0 and t.validate().images == r.written
    d = t.dropped()
    assert sum(len(v) for v in d.values()) == sum(t.sync["dropped"].values())
    partial = [k for k in range(t.frames) if 0 < sum(k in d[c] for c in d) < len(d)]
    assert len(partial) > len(t.complete_frames())  # single frames lost all over the take


def test_mono_and_rig_given(tmp_path):
    rig = placeholder_rig(["left", "right"], SIZE)
    write_rig(rig, tmp_path / "rig.toml")
    devs = SimulatedRig(2, size=SIZE, fps=FPS, clock=VirtualClock(), rng=2, pixel_format="Mono8").cameras
    r = record(devs, tmp_path / "t", seconds=0.2, fps=FPS, rig=read_rig(tmp_path / "rig.toml"))
    t = Take.open(tmp_path / "t")
    assert t.cameras == ["left", "right"] and r.frames == 10  # devices taken in rig order
    img = t.image("left", 0)
    assert img.shape == (SIZE[1], SIZE[0], 3) and np.array_equal(img[..., 0], img[..., 2])


def test_record_errors(tmp_path):
    with pytest.raises(ValueError, match="devices must not be empty"):
        record([], tmp_path / "t", seconds=1, fps=25)
    with pytest.raises(ValueError, match="seconds must be > 0"):
        record(sim_rig(1).cameras, tmp_path / "t", seconds=0, fps=25)
    bad = placeholder_rig(["a", "b", "c", "d"], SIZE)
    with pytest.raises(ValueError, match="rig has cameras"):
        record(sim_rig(2).cameras, tmp_path / "t", seconds=0.1, fps=FPS, rig=bad)
    wrong = placeholder_rig(["c0"], (10, 10))
    with pytest.raises(ValueError, match="gives 48x32 images but rig camera 'c0' is 10x10"):
        record(sim_rig(1).cameras, tmp_path / "t2", seconds=0.1, fps=FPS, rig=wrong)


@pytest.mark.parametrize(
    "spec,match",
    [
        ("sim", "SOURCE must be one of"),
        ("webcam:0", "SOURCE kind must be one of"),
        ("sim:", "names no device"),
        ("sim:x", "needs a camera count"),
        ("sim:0", "needs one camera count >= 1"),
    ],
)
def test_bad_sources(spec, match):
    with pytest.raises(ValueError, match=match):
        open_source(spec)


def test_parse_source():
    assert parse_source("aravis:fake:A,fake:B") == ("aravis", ["fake:A", "fake:B"])
    assert parse_source("gentl:/x/y,z.cti") == ("gentl", ["/x/y,z.cti"])
    assert parse_source("v4l2:/dev/video0,/dev/video2") == ("v4l2", ["/dev/video0", "/dev/video2"])
    assert len(open_source("sim:2", size=(8, 8))) == 2


def test_placeholder_rig():
    rig = placeholder_rig(["a", "b", "c", "d"], (100, 80))
    assert rig.names == ["a", "b", "c", "d"] and rig["a"].size == (100, 80)
    # every camera 3 m from the axis at 1.5 m height, looking at the centre
    for c in rig:
        assert np.hypot(*c.centre[:2]) == pytest.approx(3.0) and c.centre[2] == pytest.approx(1.5)
        uv = c.project(np.array([[0.0, 0.0, 1.0]]))[0]
        assert uv == pytest.approx([49.5, 39.5], abs=1e-6)
    with pytest.raises(ValueError, match="names must not be empty"):
        placeholder_rig([], (10, 10))


KILL_SCRIPT = """
import os, signal, sys
from ingest.devices.clock import VirtualClock
from ingest.devices.simulated import SimulatedRig
from ingest.record import record

rig = SimulatedRig(2, size=(64, 48), fps=25.0, clock=VirtualClock(), rng=3)
render = rig.cameras[1].source.render

def render_then_die(index, out):
    if index == 12:  # SIGKILL in the middle of the recording, at a fixed point of virtual time
        os.kill(os.getpid(), signal.SIGKILL)
    render(index, out)

rig.cameras[1].source.render = render_then_die
record(rig.cameras, sys.argv[1], seconds=30, fps=25.0, progress=False)
"""


def test_sigkill_leaves_a_readable_take(tmp_path, check_layout):
    out = tmp_path / "take"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(out)], cwd=ROOT, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    t = Take.open(out)
    assert t.frames >= 10
    t.validate()  # every image below `frames` readable, [sync] dropped = missing files
    assert t.sync["complete"] is False
    check_layout("take", out, "--after-crash")


def test_record_aravis_fakes(tmp_path, check_layout):
    pytest.importorskip("gi", reason="PyGObject is not installed (pip install 'pygobject<3.51')")
    from ingest.devices.protocol import BackendUnavailable

    try:
        devs = open_source("aravis:fake:F1,fake:F2", size=(64, 48), fps=30)
    except BackendUnavailable as exc:
        pytest.skip(str(exc))
    r = record(devs, tmp_path / "t", seconds=0.5, fps=30)
    t = Take.open(tmp_path / "t")
    assert t.cameras == ["F1", "F2"] and t.frames == 15 and t.validate().images == r.written
    assert all(c.completed > 0 for c in r.counters.values())
    check_layout("take", tmp_path / "t")


def test_record_from_image_folders(tmp_path):
    # files:DIR replays footage paced at its rate; frame n of every folder lands in set n
    import cv2

    for cam in ("a", "b"):
        (tmp_path / "src" / cam).mkdir(parents=True)
        for i in range(6):
            cv2.imwrite(str(tmp_path / "src" / cam / f"{i:04d}.png"), np.full((8, 10, 3), 20 * i, np.uint8))
    devs = open_source(f"files:{tmp_path / 'src'}", fps=FPS, clock=VirtualClock())
    r = record(devs, tmp_path / "t", seconds=5 / FPS, plot=False)  # fps from the devices
    t = Take.open(tmp_path / "t")
    assert t.cameras == ["a", "b"] and t.frames == 5 and t.fps == FPS and r.written == 10
    assert [int(t.image("b", i)[0, 0, 0]) for i in range(5)] == [0, 20, 40, 60, 80]


def _interrupt():
    os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize("moment", ["open", "first frame", "frame 7", "writing", "closing"])
def test_sigint_at_any_moment_finishes_a_consistent_take(tmp_path, monkeypatch, check_layout, moment):
    # Ctrl-C ends the take at the sets begun so far, like the end of `seconds`: complete
    # [sync], nothing past `frames`, and RecordInterrupted says how many sets it kept
    from ingest.record import RecordInterrupted

    before = signal.getsignal(signal.SIGINT)  # (another library's, or Python's own)
    rig = sim_rig(2)
    cam = rig.cameras[0]
    if moment == "open":
        opened = cam.open
        monkeypatch.setattr(cam, "open", lambda: (_interrupt(), opened())[1])
    elif moment in ("first frame", "frame 7"):
        at = 0 if moment == "first frame" else 7
        render = cam.source.render
        monkeypatch.setattr(cam.source, "render", lambda i, o: (i == at and _interrupt(), render(i, o))[1])
    elif moment == "writing":
        slow = TakeWriter.write_image
        monkeypatch.setattr(TakeWriter, "write_image",
                            lambda self, c, k, img: (k == 5 and c == "c1" and _interrupt(), slow(self, c, k, img))[1])
    else:
        close = TakeWriter.close
        monkeypatch.setattr(TakeWriter, "close", lambda self, **kw: (_interrupt(), close(self, **kw))[1])
    out = tmp_path / "take"
    if moment in ("open", "first frame"):  # before the first frame set was complete: no take at all
        with pytest.raises(RecordInterrupted, match="interrupted before the first frame set; no take written") as e:
            record(rig.cameras, out, seconds=2.0, fps=FPS, plot=False)
        assert e.value.result.frames == 0 and not out.exists()
        return
    with pytest.raises(RecordInterrupted, match=r"recording interrupted; the take holds \d+ frame sets") as e:
        record(rig.cameras, out, seconds=2.0, fps=FPS, plot=False)
    r = e.value.result
    assert r.interrupted
    t = Take.open(out)
    assert t.frames == r.frames and t.sync["complete"] is True
    assert t.sync.get("interrupted") is (None if moment == "closing" else True)
    assert t.validate().images == r.written
    if moment == "frame 7":
        assert 7 <= r.frames <= 9
    elif moment == "closing":
        assert r.frames == 100  # the signal came when the take was already whole
    check_layout("take", out)  # strict: nothing beyond `frames`, [sync] dropped = missing files
    assert signal.getsignal(signal.SIGINT) is before  # the handler is put back


def test_device_error_stops_and_leaves_a_readable_take(tmp_path, check_layout):
    cams = sim_rig(2).cameras
    real_fetch = cams[1].fetch
    calls = {"n": 0}

    def failing_fetch(timeout_s):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("c1: cable pulled")
        return real_fetch(timeout_s)

    cams[1].fetch = failing_fetch
    with pytest.raises(RuntimeError, match="cable pulled"):
        record(cams, tmp_path / "t", seconds=2.0, fps=FPS)
    t = Take.open(tmp_path / "t")
    # the take ends at the sets begun before the failure, finished and consistent
    assert 1 <= t.frames <= 8 and t.sync["complete"] is False and "cable pulled" in t.sync["error"]
    t.validate()
    check_layout("take", tmp_path / "t")


def test_stall_burst_keeps_sets_and_device_time_figures(tmp_path):
    # a 0.1 s stall of c1: its frames arrive in a burst; the ids keep them in their sets,
    # and the [sync] figures on device time say the exposures were simultaneous
    faults = {"c1": Faults(stall_frames={8}, stall_s=0.1)}
    r = record(sim_rig(faults=faults, trigger_jitter_ns=0.0).cameras, tmp_path / "a", seconds=0.5, fps=FPS, plot=False)
    assert r.sync.per_camera["c1"].collisions == 0 and r.sync.per_camera["c1"].realigned == 0
    assert sum(r.dropped.values()) == sum(c.missing for c in r.counters.values())
    assert Take.open(tmp_path / "a").sync["time_base"] == "device" and r.sync.max_skew_ms < 0.01
    h = record(sim_rig(faults=faults, trigger_jitter_ns=0.0).cameras, tmp_path / "b", seconds=0.5, fps=FPS,
               plot=False, time_base="host")
    assert h.sync.max_skew_ms > 50.0  # host arrival times see the burst
    with pytest.raises(ValueError, match="time_base must be one of"):
        record(sim_rig(1).cameras, tmp_path / "c", seconds=0.1, fps=FPS, time_base="gps")
