"""``studiocap export OUT --format glb|usd|abc|bvh|trc|keypoints3d --out FILE``.

A reconstruction output folder (FORMATS.md) in the formats animation, VFX and
biomechanics tools read; see :mod:`studiocap.export` and docs/FORMATS.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import check_fps_option

__all__ = ["add_parser", "run", "guess_format"]

_SUFFIX = {".glb": "glb", ".usda": "usd", ".usdc": "usd", ".usd": "usd", ".abc": "abc", ".bvh": "bvh", ".trc": "trc"}


def guess_format(target: str) -> str:
    """The export format a target file's suffix names (``keypoints3d`` for a name without one)."""
    from pathlib import Path

    suf = Path(target).suffix.lower()
    if not suf:
        return "keypoints3d"
    if suf not in _SUFFIX:
        raise ValueError(f"{target}: cannot tell the format from the suffix {suf!r}; give --format")
    return _SUFFIX[suf]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from ..export import FORMATS

    p = sub.add_parser(
        "export",
        help="export a reconstruction as glTF, USD, Alembic, BVH, TRC or keypoints3d",
        description=(
            "Export the reconstruction output folder OUT: glb (skinned body, skeleton animation, refined surface as "
            "morph targets), usd (.usda/.usdc: time-sampled surface and a UsdSkel skeleton), abc (Alembic mesh "
            "cache), bvh (skeleton motion), trc (the 13 joints as OpenSim markers), keypoints3d (a folder of "
            "EasyMocap-style per-frame JSON). See docs/FORMATS.md."
        ),
    )
    p.add_argument("recon", metavar="OUT", help="the reconstruction output folder (body.json, poses.json, meshes/)")
    p.add_argument("--format", choices=FORMATS, default=None, dest="fmt",
                   help="output format (default: from the suffix of --out; no suffix = keypoints3d)")
    p.add_argument("--out", required=True, metavar="FILE", help="file to write (a folder for keypoints3d)")
    p.add_argument("--fps", type=float, default=25.0, help="frame rate of the take [1/s], 0.1 to 1000 (default 25)")
    p.add_argument("--surface", choices=("meshes", "meshes_stc"), default="meshes",
                   help="surface to export: the refined meshes/ (default) or the silhouette fit's meshes_stc/")
    return p


def run(args: argparse.Namespace) -> int:
    import sys

    from toolkit.checks import frames_text

    from ..export import export_performance, read_performance

    from ..run_state import check_beside_output

    check_fps_option(args.fps)
    if not str(args.out).strip():
        raise ValueError("--out must name a file (or a folder for keypoints3d)")
    fmt = args.fmt or guess_format(args.out)
    named = Path(args.out).suffix.lower()
    if args.fmt and named and _SUFFIX.get(named, fmt) != fmt:
        raise ValueError(f"{args.out}: the suffix {named!r} names {_SUFFIX[named]}, not --format {fmt}")
    check_beside_output(args.out, args.recon)  # never over the reconstruction it reads
    perf = read_performance(args.recon, fps=args.fps, surface=args.surface)
    path = export_performance(perf, fmt, args.out)
    n = len(perf.frames)
    print(f"studiocap export: {fmt}, {n} frame{'' if n == 1 else 's'} -> {path}", file=sys.stderr)
    span = int(perf.frames[-1] - perf.frames[0] + 1)
    if fmt in UNIFORM_RATE_FORMATS and span > n:
        held = sorted(set(range(int(perf.frames[0]), int(perf.frames[-1]) + 1)) - {int(f) for f in perf.frames})
        print(f"studiocap export: warning: {args.recon} lacks frame(s) {frames_text(held)}; {fmt} has one frame "
              f"rate, so {path} holds {span} frames, each missing one a copy of the frame before", file=sys.stderr)
    return 0


#: Formats with one frame rate and no frame numbers: a gap is filled by the frame before.
UNIFORM_RATE_FORMATS = ("bvh", "abc")
