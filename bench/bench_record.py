"""Benchmark: record 8 simulated cameras at 1004x1004 RGB, 25 fps (issue 5).

Goal: real time, zero unreported drops, peak memory < 2 GB. Prints frames written per
second, drops (device / recorder / total, and whether every one is reported in the
take), peak RSS, bytes per frame on disk, CPU time. Run:
``.venv/bin/python bench/bench_record.py [--seconds 60] [--cameras 8] [--format jpg|png] [--out DIR]``.
The take goes to a temporary folder (deleted) unless --out is given.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import threading
import time
from pathlib import Path


class PeakRSS:
    """Samples the process's resident set size every 50 ms (psutil), keeping the peak [bytes]."""

    def __init__(self) -> None:
        import psutil

        self.proc = psutil.Process()
        self.peak = self.proc.memory_info().rss
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self.peak = max(self.peak, self.proc.memory_info().rss)

    def __enter__(self) -> "PeakRSS":
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._t.join()
        # ru_maxrss [KiB] also covers spikes between samples
        self.peak = max(self.peak, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)


def report(name: str, r, out: Path, wall_s: float, cpu_s: float, peak_rss: int, seconds: float, n_cams: int) -> None:
    from ingest.take import Take

    t = Take.open(out)
    files = [p for p in (out / "images").rglob("*") if p.is_file()]
    nbytes = sum(p.stat().st_size for p in files)
    missing = sum(len(v) for v in t.dropped().values())
    device_missing = sum(c.missing for c in r.counters.values())
    expected = t.frames * n_cams
    print(f"{name}: {n_cams} cameras, {t.frames} frame sets ({seconds:g} s asked), wall {wall_s:.1f} s, "
          f"CPU {cpu_s:.1f} s ({100 * cpu_s / wall_s:.0f}% of one core)")
    print(f"  frames written: {r.written} of {expected} ({r.written / r.wall_s:.1f} frames/s written, "
          f"{expected / seconds:.1f} frames/s needed for real time)")
    print(f"  drops: {missing} in the take = [sync] dropped {sum(t.sync['dropped'].values())} "
          f"(device-reported missing {device_missing}, recorder overflow {r.overflow}, incomplete {r.incomplete}); "
          f"unreported drops: {expected - r.written - missing}")
    print(f"  peak RSS: {peak_rss / 2**20:.0f} MiB; on disk {nbytes / max(1, len(files)) / 1024:.0f} KiB per frame "
          f"({t.image_path(t.cameras[0], t.complete_frames()[0]).suffix if t.complete_frames() else '?'}), "
          f"{nbytes / 2**20:.0f} MiB in total; max skew {r.sync.max_skew_ms:.3f} ms ({t.sync.get('time_base')} time); "
          f"peak queue {r.peak_queue}")
    print(f"  complete frame sets (every camera): {len(t.complete_frames())} of {t.frames}")
    print(f"  frames matched to no set: {r.rejected or 'none'}; device counters: "
          f"{sum(c.completed for c in r.counters.values())} completed, "
          f"{sum(c.underruns for c in r.counters.values())} underruns")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--fps", type=float, default=25.0)
    ap.add_argument("--size", default="1004x1004")
    ap.add_argument("--format", choices=("jpg", "png"), default="jpg")
    ap.add_argument("--quality", type=int, default=90)
    ap.add_argument("--writers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    from ingest.record import open_source, record

    w, h = (int(x) for x in a.size.split("x"))
    tmp = None if a.out else tempfile.mkdtemp(prefix="bench_record_")
    out = Path(a.out or os.path.join(tmp, "take"))
    try:
        devices = open_source(f"sim:{a.cameras}", fps=a.fps, size=(w, h))
        with PeakRSS() as mem:
            c0, t0 = time.process_time(), time.monotonic()
            r = record(devices, out, seconds=a.seconds, fps=a.fps, image_ext="." + a.format, jpeg_quality=a.quality,
                       n_writers=a.writers, overwrite=True, progress=True)
            wall, cpu = time.monotonic() - t0, time.process_time() - c0
        report(f"bench_record sim {w}x{h} RGB8 {a.fps:g} fps {a.format}", r, out, wall, cpu, mem.peak, a.seconds,
               a.cameras)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
