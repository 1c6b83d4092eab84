"""``studiocap render OUT --take TAKE --rig VIEWS.toml --out DIR [--frames A:B] [--orbit N]``.

Free-viewpoint video: the reconstruction in OUT, textured view-dependently from the
take's images (:mod:`toolkit.freeview`), rendered in every camera of VIEWS.toml (any rig
file) into ``DIR/<cam>/<frame>.png`` (RGBA, alpha = coverage) plus ``DIR/<cam>.mp4``.
``--orbit N`` adds N views on a circle around the actor (a turntable; their frames are
also stitched into ``DIR/turntable.mp4``, the camera moving one step per frame).
``--atlas`` also bakes a per-frame texture atlas for export (:mod:`studiocap.export.atlas`):
``DIR/atlas/<frame>.obj`` + ``.mtl`` + ``.png`` and ``DIR/atlas/<frame>.glb``.
"""

from __future__ import annotations

import argparse

from ._common import add_cluster_options, open_cluster, parse_frames, parse_size

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "render",
        help="free-viewpoint video: the reconstruction rendered from any camera",
        description=(
            "Render a reconstruction from new cameras, textured from the take's images "
            "(view-dependent, Unstructured-Lumigraph blending, occlusion-aware). Writes "
            "DIR/<cam>/<frame>.png (RGBA) and DIR/<cam>.mp4 for each camera."
        ),
    )
    p.add_argument("output", metavar="OUT", help="the reconstruction output folder (meshes/)")
    p.add_argument("--take", required=True, metavar="TAKE", help="the take OUT was reconstructed from")
    p.add_argument("--rig", default=None, metavar="VIEWS.toml", help="the cameras to render (any rig file)")
    p.add_argument("--out", required=True, metavar="DIR", help="where the images and videos go (created)")
    p.add_argument("--frames", type=parse_frames, default=None, metavar="A:B", help="half-open range of frames")
    p.add_argument("--orbit", type=int, default=0, metavar="N", help="also render N views on a circle around the actor")
    p.add_argument("--orbit-size", type=parse_size, default=None, metavar="WxH",
                   help="image size of the orbit views (default: the take's first camera)")
    p.add_argument("--meshes", choices=("refined", "stc"), default="refined",
                   help="render the refined meshes (default) or the silhouette fit's (meshes_stc/)")
    p.add_argument("--supersample", type=int, default=1, metavar="S", help="S x S rays per pixel (default 1)")
    p.add_argument("--no-video", action="store_true", help="images only, no MP4")
    p.add_argument("--atlas", action="store_true",
                   help="also bake a texture atlas per frame: DIR/atlas/<frame>.obj/.mtl/.png and .glb (needs xatlas; "
                        "baked in this process, also with --workers or --scheduler)")
    p.add_argument("--atlas-size", type=int, default=1024, metavar="TEXELS",
                   help="atlas resolution (default 1024: the layout's longer side comes out near it, e.g. 1135 x 1170, "
                        "as xatlas packs the charts)")
    add_cluster_options(p, what="one task per frame")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from ingest.take import Take
    from toolkit.mesh import read_mesh

    from ..freeview import MESH_DIRS, check_render_destination, orbit_cameras, output_frames, render_output, write_video

    if args.rig is None and args.orbit <= 0 and not args.atlas:
        raise ValueError("give --rig VIEWS.toml, --orbit N, --atlas, or several")
    if args.atlas and not 64 <= args.atlas_size <= 8192:
        raise ValueError(f"--atlas-size must be between 64 and 8192 texels, got {args.atlas_size}")
    if args.orbit < 0 or args.orbit > 3600:
        raise ValueError(f"--orbit must be between 1 and 3600 views, got {args.orbit}")
    if not 1 <= args.supersample <= 8:
        raise ValueError(f"--supersample must be between 1 and 8, got {args.supersample}")
    if args.orbit_size is not None:  # bounded before any image is allocated
        from toolkit.checks import check_image_size

        check_image_size(args.orbit_size, name="--orbit-size")
    take = Take.open(args.take)
    mesh_dir = MESH_DIRS[args.meshes]
    frames = output_frames(args.output, mesh_dir=mesh_dir, frames=args.frames)
    views = []
    if args.rig is not None:
        from calib.formats import read_rig_any

        views += list(read_rig_any(args.rig))
    orbit = []
    if args.orbit:
        first = read_mesh(Path(args.output) / mesh_dir / f"{frames[0]:06d}.ply")
        lo, hi = first.V.min(axis=0), first.V.max(axis=0)
        orbit = orbit_cameras(take.rig, (lo + hi) / 2, args.orbit, size=args.orbit_size)
        views += orbit
    names = [c.name for c in views]
    if len(set(names)) != len(names):
        raise ValueError(f"camera names must be unique, got {names}")
    check_render_destination(args.out, args.output, take.path, names + ["atlas"])
    say = None if args.quiet else (lambda msg: print(f"render: {msg}", file=sys.stderr, flush=True))
    with open_cluster(args) as runner:  # first: an unreachable scheduler is said before any work
        if args.atlas:  # baked in this process, also with a cluster (the views are the tasks)
            from ..export.atlas import write_frame_atlases

            glbs = write_frame_atlases(args.output, take, Path(args.out) / "atlas", frames=args.frames,
                                       mesh_dir=mesh_dir, size=args.atlas_size, progress=say)
            print(f"render: {len(glbs)} texture atlas(es) under {Path(args.out) / 'atlas'}")
            if not views:
                return 0
        if runner is None:
            summary = render_output(args.output, take, views, args.out, frames=args.frames, mesh_dir=mesh_dir,
                                    supersample=args.supersample, video=not args.no_video, progress=say)
        else:  # one task per frame; the workers read the views from a rig file beside the images
            from toolkit.camera import Rig
            from toolkit.rig_file import write_rig

            from ..scaleout import render_frames

            Path(args.out).mkdir(parents=True, exist_ok=True)
            views_file = Path(args.out) / ".views.toml"
            write_rig(Rig(cameras=tuple(views)), views_file)
            try:
                render_frames(args.output, take, views_file, args.out, frames=frames, mesh_dir=mesh_dir,
                              supersample=args.supersample, video=not args.no_video, runner=runner, progress=say)
            finally:
                views_file.unlink(missing_ok=True)
            print(f"render: {len(frames) * len(views)} images of {len(frames)} frame(s) in {len(views)} view(s) "
                  f"under {args.out} on {runner.workers} worker(s)")
            summary = None
    if orbit and not args.no_video:
        import cv2

        frames_done = summary.frames if summary is not None else frames
        steps = []
        for j, cam in enumerate(orbit):
            f = frames_done[j % len(frames_done)]
            im = cv2.imread(str(Path(args.out) / cam.name / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED)
            steps.append(cv2.cvtColor(im, cv2.COLOR_BGRA2RGBA))
        write_video(steps, Path(args.out) / "turntable.mp4", fps=take.fps)
    if summary is None:
        return 0
    print(f"render: {summary.images} images of {len(summary.frames)} frame(s) in {len(views)} view(s) "
          f"under {summary.folder}, {summary.seconds_per_view:.2f} s per frame and view"
          + (f", {len(summary.videos)} video(s)" if summary.videos else ""))
    return 0
