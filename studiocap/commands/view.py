"""``studiocap view OUT [--out DIR] [--no-open]``: an offline browser viewer of a reconstruction.

Writes ``DIR/index.html`` (default ``OUT/view/``) playing the animated ``.glb`` with
orbit controls (three.js copied next to the page, :mod:`studiocap.export.viewer`) and
opens it in the default browser.
"""

from __future__ import annotations

import argparse

from ._common import check_fps_option

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "view",
        help="write and open an HTML page that plays the reconstruction (three.js, works offline)",
        description=(
            "Write DIR/index.html (default OUT/view/) with the animated glTF export of the reconstruction OUT, "
            "three.js and orbit controls, all files next to the page so it works offline from file://; then open "
            "it in the default browser."
        ),
    )
    p.add_argument("recon", metavar="OUT", help="the reconstruction output folder (body.json, poses.json, meshes/)")
    p.add_argument("--out", default=None, metavar="DIR", help="folder of the page (default OUT/view)")
    p.add_argument("--fps", type=float, default=25.0, help="frame rate of the take [1/s], 0.1 to 1000 (default 25)")
    p.add_argument("--no-open", action="store_true", help="write the page only")
    return p


def run(args: argparse.Namespace) -> int:
    import sys
    import webbrowser
    from pathlib import Path

    from ..export import read_performance
    from ..export.viewer import write_viewer

    check_fps_option(args.fps)
    folder = Path(args.out) if args.out else Path(args.recon) / "view"
    page = write_viewer(read_performance(args.recon, fps=args.fps), folder, title=f"studiocap: {Path(args.recon).resolve().name}")
    print(page)
    if not args.no_open and not webbrowser.open(page.resolve().as_uri()):
        print(f"studiocap view: no browser to open; open {page} by hand", file=sys.stderr)
    return 0
