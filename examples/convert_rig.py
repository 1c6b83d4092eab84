"""Bring a studio's rig in: read it in any format, check units and axes, write every format.

Reads IN (format guessed from the file, or ``--from``; by default the Pose2Sim demo's
Qualisys calibration from ``../shared`` when present, else a simulated studio rig), prints
what :func:`calib.formats.check_rig_axes` finds, writes the rig in every format under OUT
(``OUT/<format>/...``), reads each back and prints how far its pixels moved: the largest
difference over a 3D grid of points that every camera sees (in front of it, in its image).

    .venv/bin/python examples/convert_rig.py --out /tmp/rigs
    .venv/bin/python examples/convert_rig.py --rig camera_array.toml --out /tmp/rigs
"""

from __future__ import annotations

import argparse
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

DEMO = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose2sim-demo" / "calibration" / "Calib.qca.txt"
#: Where each format is written under OUT/<format>/ (a file, or a folder of camera files);
#: a format not listed is written to a folder named after it.
TARGETS = {"studiocap": "rig.toml", "anipose": "calibration.toml", "caliscope": "camera_array.toml",
           "easymocap": "easymocap", "opencv": "opencv", "qualisys": "rig.qca.txt", "vicon": "rig.xcp",
           "opencap": "opencap", "biocv": "biocv"}


def visible_grid(cam, centres: np.ndarray, *, steps: int = 25) -> np.ndarray:
    """Points of a grid over the cameras' bounding box (1 m margin) that ``cam`` sees, ``(k, 3)`` [m]."""
    lo, hi = centres.min(axis=0) - 1.0, centres.max(axis=0) + 1.0
    axes = [np.linspace(a, b, steps) for a, b in zip(lo, hi)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return X[(cam.depth(X) > 0.3) & cam.in_image(cam.project(X))]


def max_pixel_difference(rig_a, rig_b) -> float:
    """Largest reprojection difference [px] between two rigs over points every camera sees."""
    centres = np.array([c.centre for c in rig_a])
    worst = 0.0
    for a, b in zip(rig_a, rig_b, strict=True):
        X = visible_grid(a, centres)
        if len(X):
            worst = max(worst, float(np.abs(a.project(X) - b.project(X)).max()))
    return worst


def main(argv: Sequence[str] | None = None) -> int:
    from calib.formats import FORMAT_NAMES, check_rig_axes, guess_format, read_rig_any, write_rig_any

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", help="rig file or folder to read (default: the Pose2Sim demo's Qualisys file)")
    ap.add_argument("--from", dest="from_fmt", choices=FORMAT_NAMES, help="its format (default: guessed)")
    ap.add_argument("--out", required=True, help="output folder")
    args = ap.parse_args(argv)

    out = Path(args.out)
    src = args.rig
    if src is None:
        if DEMO.is_file():
            src = DEMO
        else:
            from studiocap.simulate.rig import studio_rig

            src = write_rig_any(studio_rig(n_cameras=4, size=(640, 480)), out / "simulated" / "rig.toml")
    fmt = args.from_fmt or guess_format(src)
    rig = read_rig_any(src, fmt)
    print(f"read {src} ({fmt}): {len(rig)} cameras {', '.join(rig.names)}")
    problems = check_rig_axes(rig)
    for p in problems:
        print(f"warning: {p.message}")
    if not problems:
        print("units and axes: metres, +Z up")
    for name in FORMAT_NAMES:
        with warnings.catch_warnings(record=True) as caught:  # what a format cannot hold (Vicon: tangential terms)
            warnings.simplefilter("always")
            path = write_rig_any(rig, out / name / TARGETS.get(name, name), name)
        for w in caught:
            print(f"warning: {name}: {w.message}")
        back = read_rig_any(path, name)
        print(f"{name:>10}: {path}  max reprojection difference {max_pixel_difference(rig, back):.2e} px")
    try:
        from aniposelib.cameras import CameraGroup
    except ImportError:
        return 0
    group = CameraGroup.load(str(out / "anipose" / TARGETS["anipose"]))
    centres = np.array([c.centre for c in rig])
    worst = 0.0
    for cam, acam in zip(rig, group.cameras, strict=True):
        X = visible_grid(cam, centres)
        worst = max(worst, float(np.abs(acam.project(X).reshape(-1, 2) - cam.project(X)).max()))
    print(f"aniposelib CameraGroup.load of calibration.toml: max reprojection difference {worst:.2e} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
