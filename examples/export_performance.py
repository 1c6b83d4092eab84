"""Export a reconstruction to every format studiocap writes, and the offline viewer page.

Usage::

    python examples/export_performance.py --out exported [--recon OUT] [--frames 12]

With ``--recon`` it exports that reconstruction output folder (``studiocap reconstruct``
or ``studiocap demo``'s ``recon/``); without, it first writes a small synthetic one from
the body model (:func:`studiocap.export.sample.write_sample_output`). Writes
``performance.glb``, ``performance.usda``, ``performance.abc`` (where alembic3d is
installed), ``performance.bvh``, ``performance.trc``, ``keypoints3d/`` and
``view/index.html``, and prints each file's size. The same as ``studiocap export OUT
--format FMT --out FILE`` for each format and ``studiocap view OUT``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from studiocap.export import export_performance, read_performance
from studiocap.export.alembic import have_alembic

__all__ = ["TARGETS", "export_all", "main"]

TARGETS = {"glb": "performance.glb", "usd": "performance.usda", "abc": "performance.abc", "bvh": "performance.bvh",
           "trc": "performance.trc", "keypoints3d": "keypoints3d"}


def export_all(recon: Path, out: Path, *, fps: float = 25.0) -> dict[str, Path]:
    """Export ``recon`` in every available format into ``out``; returns ``{format: path}``."""
    perf = read_performance(recon, fps=fps)
    written = {}
    for fmt, name in TARGETS.items():
        if fmt == "abc" and not have_alembic():
            print("export_performance: alembic3d is not installed; skipping .abc", file=sys.stderr)
            continue
        written[fmt] = export_performance(perf, fmt, out / name)
    try:
        from studiocap.export.viewer import write_viewer

        written["view"] = write_viewer(perf, out / "view")
    except OSError as exc:  # three.js not installed
        print(f"export_performance: no viewer: {exc}", file=sys.stderr)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--recon", type=Path, default=None, help="reconstruction output folder (default: a synthetic one)")
    parser.add_argument("--frames", type=int, default=12, help="frames of the synthetic reconstruction (default 12)")
    parser.add_argument("--resolution", type=int, default=24, help="body model resolution of the synthetic one (default 24)")
    args = parser.parse_args(argv)
    try:
        recon = args.recon
        if recon is None:
            from studiocap.export.sample import write_sample_output

            recon = write_sample_output(args.out / "recon", frames=args.frames, resolution=args.resolution)
        written = export_all(recon, args.out)
    except (ValueError, TypeError, OSError) as exc:
        print(f"export_performance: error: {exc}", file=sys.stderr)
        return 2
    for fmt, p in written.items():
        size = sum(f.stat().st_size for f in p.parent.rglob("*") if f.is_file()) if fmt == "view" else (
            sum(f.stat().st_size for f in p.glob("*")) if p.is_dir() else p.stat().st_size)
        print(f"{fmt:12s} {size / 1e6:8.3f} MB  {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
