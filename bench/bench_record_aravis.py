"""Benchmark: record 8 Aravis in-process fake cameras at 1004x1004 Mono8, 30 fps (issue 5).

The same figures as bench_record.py (frames written per second, drops, peak RSS, bytes
per frame). Needs the Aravis back-end (gir1.2-aravis-0.8 and pygobject<3.51). Run:
``.venv/bin/python bench/bench_record_aravis.py [--seconds 60] [--cameras 8] [--format jpg|png]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_record import PeakRSS, report  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--size", default="1004x1004")
    ap.add_argument("--format", choices=("jpg", "png"), default="jpg")
    ap.add_argument("--quality", type=int, default=90)
    ap.add_argument("--writers", type=int, default=2)
    ap.add_argument("--sync", choices=("timestamp", "frame_id"), default="timestamp")
    ap.add_argument("--buffers", type=int, default=16, help="stream buffers per camera")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    from ingest.devices.aravis import AravisCamera
    from ingest.record import record

    w, h = (int(x) for x in a.size.split("x"))
    tmp = None if a.out else tempfile.mkdtemp(prefix="bench_record_aravis_")
    out = Path(a.out or os.path.join(tmp, "take"))
    try:
        devices = [AravisCamera(f"fake:B{i}", size=(w, h), fps=a.fps, pixel_format="Mono8", name=f"c{i}", n_buffers=a.buffers)
                   for i in range(a.cameras)]
        with PeakRSS() as mem:
            c0, t0 = time.process_time(), time.monotonic()
            # the fakes free-run, each on its own phase (no trigger): group by timestamp
            # within half a period, as ROS message_filters' approximate policy would
            r = record(devices, out, seconds=a.seconds, fps=a.fps, by=a.sync, tolerance=0.5,
                       image_ext="." + a.format, jpeg_quality=a.quality, n_writers=a.writers, overwrite=True,
                       progress=True)
            wall, cpu = time.monotonic() - t0, time.process_time() - c0
        report(f"bench_record_aravis fake {w}x{h} Mono8 {a.fps:g} fps {a.format}", r, out, wall, cpu, mem.peak,
               a.seconds, a.cameras)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
