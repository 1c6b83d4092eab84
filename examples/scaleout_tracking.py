"""Per-frame stages as Dask tasks: silhouettes, then pose tracking in overlapping chunks.

Usage::

    .venv/bin/python examples/scaleout_tracking.py --out DIR [--frames 8] [--workers 2] [--chunk 4]

Simulates a small studio session, keeps every frame's silhouettes with one task per frame
(``OUT/.work/silhouettes/``), then tracks the actor in chunks of ``--chunk`` frames (two
frames of overlap) on a ``LocalCluster`` of ``--workers`` processes
(:func:`studiocap.chunks.track_chunked`; ``--workers 0``: in this process). The true
shape and the true pose of frame 0 stand in for the fitted ones. Prints each chunk's
start, the overlap disagreement and the mean joint error against the truth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=4)
    ap.add_argument("--size", type=int, default=96, help="image size [px]")
    ap.add_argument("--evals", type=int, default=30, help="pose evaluations per frame and level")
    args = ap.parse_args(argv)

    from studiocap.chunks import KeptSilhouetteEnergy, silhouette_frames, track_chunked
    from studiocap.scaleout import open_runner
    from studiocap.simulate.session import simulate_session
    from toolkit.body.model import read_body_json, read_poses_json
    from toolkit.fit.tracking import PoseOptions

    try:
        sim = args.out / "sim"
        if not (sim / "take").is_dir():
            simulate_session(sim, actor="template", n_frames=args.frames, size=(args.size, args.size), n_cameras=4, init_frames=1,
                             calibration_frames=0, hidden_cameras=0, resolution=12)
        model, shape = read_body_json(sim / "truth" / "body.json")
        truth = read_poses_json(sim / "truth" / "poses.json")
        start = np.asarray(truth["frames"][0]["values"], dtype=float)
        with open_runner(workers=args.workers or None) as runner:
            silhouette_frames(sim / "take", args.out / "recon", range(args.frames), runner=runner)
            energy = KeptSilhouetteEnergy(str(sim / "take"), str(args.out / "recon"), 2)
            res = track_chunked(energy, model.resolution, shape, start, start_frame=0, span=(0, args.frames),
                                length=args.chunk, overlap=2, levels=[1, 0],
                                options=PoseOptions(max_evals=args.evals, sweeps=1), runner=runner, progress=print)
    except (OSError, ValueError) as exc:
        print(f"scaleout_tracking: {exc}", file=sys.stderr)
        return 2
    for o in res.overlap_report():
        print(f"overlap of chunks {o['chunks']} (frames {o['frames']}): mean {1000 * o['mean_disagreement_m']:.1f} mm, "
              f"switch at frame {o['switch_frame']} ({1000 * o['switch_disagreement_m']:.1f} mm)")
    true_j = {int(fr["frame"]): np.asarray(fr["positions"]) for fr in truth["frames"]}
    err = [np.linalg.norm(model.evaluate(shape, p).joints - true_j[int(f)], axis=1).mean()
           for f, p in zip(res.track.frames, res.track.poses)]
    print(f"mean joint error over {len(err)} frames: {1000 * float(np.mean(err)):.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
