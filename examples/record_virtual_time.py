"""Record a simulated studio on virtual time, interrupt it, and read the take back.

What a test of a recording set-up does (paper Sect. 4): eight simulated cameras on a
hardware trigger line run on a :class:`ingest.devices.clock.VirtualClock`, so the
:class:`ingest.record.Recorder` polls them and moves the clock itself: the take comes out
the same on any machine, without waiting for real time. A camera is told to drop two
frames; a Ctrl-C (SIGINT) arrives at exposure ``--interrupt-at``: the recorder finishes
the take at the sets begun so far and says how many it kept.

Run: ``.venv/bin/python examples/record_virtual_time.py --out /tmp/take [--cameras 8]
[--size 64x48] [--seconds 2] [--interrupt-at 30]``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from ingest.devices.clock import VirtualClock
from ingest.devices.simulated import Faults, SimulatedRig
from ingest.record import RecordInterrupted, record
from ingest.take import Take


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--cameras", type=int, default=8)
    p.add_argument("--size", default="64x48")
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--interrupt-at", type=int, default=30, help="exposure at which SIGINT comes (-1: never)")
    a = p.parse_args(argv)
    w, h = (int(v) for v in a.size.split("x"))
    rig = SimulatedRig(a.cameras, size=(w, h), fps=a.fps, clock=VirtualClock(), rng=0,
                       faults={"c1": Faults(drop_frames={3, 4})})
    if a.interrupt_at >= 0:
        render = rig.cameras[0].source.render

        def render_then_interrupt(index: int, out) -> None:
            if index == a.interrupt_at:
                os.kill(os.getpid(), signal.SIGINT)  # as a Ctrl-C would
            render(index, out)

        rig.cameras[0].source.render = render_then_interrupt
    try:
        r = record(rig.cameras, a.out, seconds=a.seconds, fps=a.fps, plot=False, overwrite=True)
        print(f"recorded {r.frames} frame sets")
    except RecordInterrupted as stop:
        r = stop.result
        print(f"interrupted: kept {r.frames} frame sets")
    t = Take.open(a.out)
    s = t.validate()
    print(f"take {t.path}: {t.frames} frames x {len(t.cameras)} cameras, {s.images} images, {s.missing} dropped "
          f"({', '.join(f'{c} {v}' for c, v in t.sync['dropped'].items() if v) or 'none'}), "
          f"max skew {t.sync['max_skew_ms']:.4f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
