"""``studiocap simulate``: a simulated studio session (take, calibration footage, truth).

``studiocap simulate --out DIR [--frames N] [--size WxH] [--seed S]`` writes ``DIR/take/``,
``DIR/calibration/`` and ``DIR/truth/`` (``docs/FORMATS.md``); see
:func:`studiocap.simulate.session.simulate_session`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import check_fps_option, parse_size

__all__ = ["add_parser", "run"]


#: Most frames a simulated take may have (``simulate`` and ``demo``).
MAX_FRAMES = 100_000

def _floats5(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 5:
        raise argparse.ArgumentTypeError(f"distortion must be 5 comma-separated numbers k1,k2,p1,p2,k3, got {text!r}")
    return vals


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from studiocap.simulate.actors import ACTORS
    from studiocap.simulate.motion import MOTIONS

    p = sub.add_parser(
        "simulate",
        help="simulate a studio session: take, calibration footage and ground truth",
        description="Render a simulated studio session into DIR: DIR/take/ (images and clean plates, exact "
        "geometry, no colour transforms, no masks), DIR/calibration/ (board footage and board.toml, the layout "
        "'studiocap calibrate' reads) and DIR/truth/ (exact rig with colour transforms, body, poses, meshes with "
        "and without dynamic detail, silhouettes).",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write")
    p.add_argument("--frames", type=int, default=30, metavar="N", help="frames of the take (default 30)")
    p.add_argument("--size", type=parse_size, default=(512, 512), metavar="WxH",
                   help="image size of every camera (default 512x512; the paper's studio: 1004x1004)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of every random choice (default 0)")
    p.add_argument("--cameras", type=int, default=8, metavar="N", help="number of cameras (default 8)")
    p.add_argument("--fov", type=float, default=52.0, metavar="DEG",
                   help="horizontal field of view of the cameras [deg] (default 52)")
    p.add_argument("--distortion", type=_floats5, default=None, metavar="K1,K2,P1,P2,K3",
                   help="OpenCV distortion of the cameras (default -0.08,0.02,0,0,0; 0,0,0,0,0 for none)")
    p.add_argument("--motion", choices=MOTIONS, default="both",
                   help="what follows the initialization pose: a walk with a turn, Tai Chi, both (default), still")
    p.add_argument("--actor", choices=ACTORS, default="base-mesh",
                   help="who is filmed: 'base-mesh' (default; an independent rigged CC0 body from "
                        "../shared/data/actors, or $STUDIOCAP_ACTORS_DIR; proportions by seed) or 'template' "
                        "(the body model's own template, reshaped by seed: an identity test that needs no data)")
    p.add_argument("--hidden-cameras", type=int, default=1, metavar="N",
                   help="cameras the take does not contain, for evaluation: truth/hidden/ (default 1; at most half the cameras)")
    p.add_argument("--fps", type=float, default=25.0, help="frame rate [1/s], 0.1 to 1000 (default 25)")
    p.add_argument("--init-frames", type=int, default=None, metavar="K",
                   help="frames of the initialization pose at the start (default 8, or all frames of a shorter take)")
    p.add_argument("--resolution", type=int, default=32, metavar="R",
                   help="body template resolution (default 32, about 4k vertices)")
    p.add_argument("--noise", type=float, default=2.0, metavar="SIGMA", help="sensor noise [grey levels] (default 2)")
    p.add_argument("--color-strength", type=float, default=1.0, metavar="X",
                   help="scale of the per-camera colour responses (0: identical cameras; default 1)")
    p.add_argument("--no-detail", action="store_true", help="leave out the dynamic surface detail")
    p.add_argument("--calibration-frames", type=int, default=30, metavar="N",
                   help="board poses of the calibration footage (default 30; 0 for none)")
    p.add_argument("--board", choices=("charuco", "chessboard", "both"), default="both",
                   help="calibration board: 'both' (default) writes ChArUco footage to DIR/calibration/ and "
                        "chessboard footage to DIR/calibration_chessboard/")
    p.add_argument("--overwrite", action="store_true", help="replace an existing session in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def run(args: argparse.Namespace) -> int:
    from studiocap.simulate.session import simulate_session

    check_fps_option(args.fps)
    if not 1 <= args.frames <= MAX_FRAMES:  # bounded before the motion arrays are allocated
        raise ValueError(f"--frames must lie in [1, {MAX_FRAMES}], got {args.frames}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if not 1 <= args.cameras <= 256:
        raise ValueError(f"--cameras must lie in [1, 256], got {args.cameras}")
    if not 0 <= args.hidden_cameras <= max(1, args.cameras // 2):
        raise ValueError(f"--hidden-cameras must lie in [0, {max(1, args.cameras // 2)}] (at most half of "
                         f"--cameras {args.cameras}), got {args.hidden_cameras}")
    if args.init_frames is None:
        args.init_frames = min(8, args.frames)
    elif not 0 <= args.init_frames <= args.frames:  # given: never clamped
        raise ValueError(f"--init-frames must lie in [0, --frames {args.frames}], got {args.init_frames}")
    s = simulate_session(
        args.out, n_frames=args.frames, size=args.size, seed=args.seed, n_cameras=args.cameras, fov_deg=args.fov,
        distortion=args.distortion, motion=args.motion, actor=args.actor, hidden_cameras=args.hidden_cameras,
        fps=args.fps, init_frames=args.init_frames, resolution=args.resolution, noise_sigma=args.noise,
        color_strength=args.color_strength, detail=not args.no_detail, calibration_frames=args.calibration_frames,
        board=args.board, overwrite=args.overwrite, progress=not args.quiet,
    )
    wrote = [s.take] + ([s.calibration] if Path(s.calibration).is_dir() else []) + [s.truth]
    print(f"wrote {', '.join(map(str, wrote))} ({s.frames} frame{'' if s.frames == 1 else 's'}, "
          f"{len(s.cameras)} cameras)")
    return 0
