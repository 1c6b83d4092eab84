"""Tests of ingest.sync: grouping frames into synchronized sets, drops, skew, drift."""

from __future__ import annotations

import numpy as np
import pytest

from ingest.devices.simulated import Faults, SimulatedRig, VirtualClock
from ingest.sync import (
    Assigned,
    Dropped,
    FrameMeta,
    Rejected,
    SyncResult,
    Synchronizer,
    plot_sync,
    sync_rows,
    sync_summary,
    synchronize,
)

MS = 1_000_000
P = 40 * MS  # 25 fps


def metas(cam, ids, times_ms, dev=None):
    return [FrameMeta(cam, i, int(round(t * MS)), None if dev is None else int(d)) for i, t, d in
            zip(ids, times_ms, dev if dev is not None else [None] * len(ids))]


def test_exact_wrap_drop_and_skew():
    frames = {
        "a": metas("a", [65534, 65535, 1, 2], [0, 40, 80, 120]),
        "b": metas("b", [10, 11, 13], [0.5, 40.5, 120.5]),  # 12 lost
    }
    for by in ("frame_id", "timestamp"):
        r = synchronize(frames, fps=25, by=by, frame_id_style="gev16")
        assert r.n_sets == 4
        np.testing.assert_array_equal(r.table, [[0, 0], [1, 1], [2, -1], [3, 2]])
        np.testing.assert_array_equal(r.frame_ids[:, 0], [65534, 65535, 1, 2])
        assert r.max_skew_ms == pytest.approx(0.5)
        assert np.isnan(r.skew_ms[2])
        assert r.per_camera["b"].dropped == 1 and r.per_camera["a"].dropped == 0
        assert r.per_camera["b"].id_gaps == 1 and r.per_camera["a"].id_gaps == 0
        assert r.per_camera["a"].fps == pytest.approx(25.0)
        assert r.per_camera["a"].jitter_ms == pytest.approx(0.0, abs=1e-9)
        assert np.isnan(r.per_camera["a"].drift_ppm)  # no device timestamps


def test_lost_first_frame_aligns_by_time():
    # camera b's first frame is the second set's: ids alone cannot say so, time does
    frames = {"a": metas("a", [1, 2, 3], [0, 40, 80]), "b": metas("b", [501, 502], [40.2, 80.2])}
    r = synchronize(frames, fps=25, frame_id_style="u64")
    np.testing.assert_array_equal(r.table, [[0, -1], [1, 0], [2, 1]])


def test_duplicates_reorder_collisions():
    frames = {
        "a": metas("a", [1, 2, 2, 4, 3, 5], [0, 40, 40, 120, 121, 160]),  # dup 2; 3 arrives after 4
        "b": metas("b", [1, 2, 3, 4, 5], [0, 40, 80, 120, 160]),
    }
    r = synchronize(frames, fps=25, frame_id_style="u64")
    pa = r.per_camera["a"]
    assert (pa.duplicates, pa.reordered, pa.dropped, pa.id_gaps) == (1, 1, 0, 0)
    np.testing.assert_array_equal(r.table[:, 0], [0, 1, 4, 3, 5])  # the late frame 3 still in set 2


def test_timestamp_mode_unmatched_and_collision():
    frames = {
        "a": metas("a", [1, 2, 3], [0, 40, 80]),
        "b": metas("b", [1, 2, 3, 4], [0, 20, 40, 81]),  # 20 ms is half a period off: unmatched
    }
    r = synchronize(frames, fps=25, by="timestamp", tolerance=0.25, frame_id_style="u64")
    pb = r.per_camera["b"]
    assert pb.unmatched == 1 and pb.dropped == 0
    np.testing.assert_array_equal(r.table[:, 1], [0, 2, 3])
    frames["b"] = metas("b", [1, 2, 3], [0, 38, 42])  # two frames for set 1
    r = synchronize(frames, fps=25, by="timestamp", frame_id_style="u64")
    assert r.per_camera["b"].collisions == 1 and r.per_camera["b"].dropped == 1


def test_device_time_base_and_drift():
    n = 50
    t = np.arange(n) * 40.0
    host_jitter = np.where(np.arange(n) % 2, 3.0, 0.0)  # 3 ms arrival jitter on every other frame
    dev = (1e12 + t * MS * (1 + 50e-6)).astype(np.int64)  # device clock 50 ppm fast, offset 1000 s
    frames = {"a": metas("a", range(1, n + 1), t + host_jitter, dev=dev),
              "b": metas("b", range(1, n + 1), t + 0.1, dev=(t * MS + 5e11).astype(np.int64)),
              "c": metas("c", range(1, n + 1), t + 0.2, dev=dev)}
    host = synchronize(frames, fps=25, frame_id_style="u64")
    devb = synchronize(frames, fps=25, frame_id_style="u64", time_base="device")
    assert host.per_camera["a"].jitter_ms == pytest.approx(1.5, abs=0.01)
    assert devb.per_camera["a"].jitter_ms < 0.01  # device time removes arrival jitter
    assert host.max_skew_ms == pytest.approx(3.0, abs=0.21) and devb.max_skew_ms < 1.6
    # drift needs a quiet host clock: 3 ms arrival jitter over 2 s blurs it by ~100 ppm
    assert host.per_camera["c"].drift_ppm == pytest.approx(50.0, abs=0.1)
    assert host.per_camera["b"].drift_ppm == pytest.approx(0.0, abs=0.1)
    assert abs(host.per_camera["a"].drift_ppm - 50.0) < 500.0


def test_online_events_and_reorder_window():
    s = Synchronizer(["a", "b"], fps=25, frame_id_style="u64", reorder_window=1)
    assert s.add(FrameMeta("a", 0, 0)) == []  # waits for every camera's first frame
    ev = s.add(FrameMeta("b", 0, 100_000))
    assert [type(e) for e in ev] == [Assigned, Assigned] and s.started and s.t0_ns == 0
    s.add(FrameMeta("a", 1, P))
    ev = s.add(FrameMeta("a", 3, 3 * P))  # a skipped id 2; window 1: set 1 settles, set 2 still open
    assert [e for e in ev if isinstance(e, Dropped)] == []
    ev = s.add(FrameMeta("a", 4, 4 * P))
    assert Dropped("a", 2) in ev
    late = s.add(FrameMeta("a", 2, 4 * P + 10))
    assert [e.reason for e in late if isinstance(e, Rejected)] == ["late"]
    ev = s.finish(6)
    assert sorted(e.index for e in ev if isinstance(e, Dropped) and e.camera == "b") == [1, 2, 3, 4, 5]
    assert s.counts("a")["late"] == 1


def test_simulated_rig_drops_match_faults():
    clock = VirtualClock()
    faults = {"c1": Faults(drop_frames={3, 4, 10}), "c2": Faults(drop_frames={0}, duplicate_frames={7})}
    rig = SimulatedRig(3, clock=clock, size=(8, 8), rng=3, faults=faults, trigger_jitter_ns=2000.0,
                       host_jitter_ns=100_000.0, frame_id_style="gev16")
    got = {c.name: [] for c in rig}
    with rig:
        rig.start()
        for _ in range(20):
            clock.advance(P)
            for c in rig:
                while (f := c.try_fetch()) is not None:
                    with f:
                        got[c.name].append(FrameMeta.of(f))
    r = synchronize(got, fps=25)
    assert {c: r.per_camera[c].dropped for c in got} == {"c0": 0, "c1": 3, "c2": 1}
    assert r.per_camera["c2"].duplicates == 1
    assert r.max_skew_ms < 1.0  # hardware trigger: µs jitter plus ~0.1 ms arrival jitter
    summary = sync_summary(r)
    assert summary["dropped"] == {"c0": 0, "c1": 3, "c2": 1} and summary["max_skew_ms"] == pytest.approx(r.max_skew_ms)
    rows = sync_rows(r)
    assert len(rows) == r.n_sets * 3 - 4 and rows[0][0] == 0 and {x[1] for x in rows} == {"c0", "c1", "c2"}


def test_plot(tmp_path):
    r = synchronize({"a": metas("a", [1, 2, 4], [0, 40, 120]), "b": metas("b", [1, 2, 3], [1, 41, 81])},
                    fps=25, frame_id_style="u64")
    plot_sync(r, tmp_path / "sync.png")
    import cv2

    img = cv2.imread(str(tmp_path / "sync.png"))
    assert img is not None and img.shape[0] > 100


def test_empty_input():
    r = synchronize({"a": [], "b": []}, fps=25)
    assert isinstance(r, SyncResult) and r.n_sets == 0 and r.max_skew_ms == 0.0 and r.table.shape == (0, 2)


def test_bad_input():
    with pytest.raises(ValueError, match="cameras must be distinct"):
        Synchronizer(["a", "a"], fps=25)
    with pytest.raises(ValueError, match="fps must be > 0"):
        Synchronizer(["a"], fps=0)
    with pytest.raises(ValueError, match="tolerance must be <= 0.5"):
        Synchronizer(["a"], fps=25, tolerance=0.7)
    with pytest.raises(ValueError, match="by must be one of"):
        Synchronizer(["a"], fps=25, by="magic")
    with pytest.raises(ValueError, match=r"frame_id_style\['a'\] must be one of"):
        Synchronizer(["a"], fps=25, frame_id_style="gev32")
    s = Synchronizer(["a"], fps=25)
    with pytest.raises(ValueError, match="meta.camera must be one of"):
        s.add(FrameMeta("z", 1, 0))
    with pytest.raises(TypeError, match="meta must be a FrameMeta"):
        s.add((1, 2, 3))
    with pytest.raises(ValueError, match="time_base='device' needs device timestamps"):
        synchronize({"a": metas("a", [1], [0])}, fps=25, time_base="device")
    with pytest.raises(TypeError, match="result must be a SyncResult"):
        sync_summary({})


def test_realign_after_steady_shift_only():
    # camera b's ids jump by 5 (a restart) while its times keep the timeline: after
    # `realign_after` frames with the same shift it is re-aligned; one late frame is not
    a_ids, times = list(range(1, 13)), [40.0 * k for k in range(12)]
    b_ids = [1, 2, 3, 4, 10, 11, 12, 13, 14, 15, 16, 17]
    r = synchronize({"a": metas("a", a_ids, times), "b": metas("b", b_ids, [t + 0.2 for t in times])},
                    fps=25, frame_id_style="u64")
    pb = r.per_camera["b"]
    assert pb.realigned == 1 and r.max_skew_ms == pytest.approx(0.2)
    # the frames off the timeline waited until the shift was proven: none in a wrong set
    assert pb.dropped == 0 and pb.collisions == 0 and pb.id_gaps == 5
    np.testing.assert_array_equal(r.table[:, 1], np.arange(12))
    late = [0, 40, 80, 150, 160, 200]  # one frame 30 ms late: kept by its id, no realignment
    r = synchronize({"a": metas("a", range(1, 7), [40.0 * k for k in range(6)]), "b": metas("b", range(1, 7), late)},
                    fps=25, frame_id_style="u64")
    assert r.per_camera["b"].realigned == 0 and r.per_camera["b"].dropped == 0
    assert r.max_skew_ms == pytest.approx(30.0)


def test_align_first_for_software_trigger():
    # irregular triggers (host timing): b answers each trigger 25 ms after a; by time alone
    # its first frame would fall into set 1 (25 ms > a quarter period of a 50 fps clock)
    trig = [0, 55, 170, 250]
    s = Synchronizer(["a", "b"], fps=50, frame_id_style="u64", align="first", realign_after=None)
    ev = []
    for k, t in enumerate(trig):
        ev += s.add(FrameMeta("a", 100 + k, t * MS))
        ev += s.add(FrameMeta("b", 7 + k, (t + 25) * MS))
    ev += s.finish()
    got = sorted((e.camera, e.index, e.meta.frame_id) for e in ev if isinstance(e, Assigned))
    assert got == [("a", k, 100 + k) for k in range(4)] + [("b", k, 7 + k) for k in range(4)]
    with pytest.raises(ValueError, match="align='first' needs by='frame_id'"):
        Synchronizer(["a"], fps=25, by="timestamp", align="first")


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(
    drops=st.lists(st.sets(st.integers(0, 39), max_size=12), min_size=2, max_size=4),
    first_ids=st.lists(st.integers(65300, 65535), min_size=4, max_size=4),
    jitter_ms=st.lists(st.floats(-3.0, 3.0), min_size=160, max_size=160),
    by=st.sampled_from(["frame_id", "timestamp"]),
)
def test_drops_recovered_exactly(drops, first_ids, jitter_ms, by):
    # invariant: with set 0 and the last set complete, the sets each camera lacks are
    # exactly the frames it dropped, whatever the ids' wrap and a few ms of jitter
    n = 40
    frames = {}
    for c, dropped in enumerate(drops):
        dropped = dropped - {0, n - 1}
        keep = [k for k in range(n) if k not in dropped]
        ids = [(first_ids[c] - 1 + k) % 65535 + 1 for k in keep]
        times = [40.0 * k + jitter_ms[(c * n + k) % 160] for k in keep]
        frames[f"c{c}"] = metas(f"c{c}", ids, times)
    r = synchronize(frames, fps=25, by=by, frame_id_style="gev16")
    assert r.n_sets == n
    for j, (c, dropped) in enumerate(zip(frames, drops)):
        assert set(np.nonzero(r.table[:, j] < 0)[0]) == dropped - {0, n - 1}
    assert r.max_skew_ms <= 6.0 + 1e-9
