"""Import multi-view footage into a take and check its silhouettes against the truth.

Usage::

    python examples/ingest_footage.py --out DIR [--size 256] [--frames 12] [--video-camera c0]
        [--plates png|video|none] [--range A:B]

What a studio user does with footage recorded by other software, shown end to end on
the simulated studio:

1. simulate a session (``studiocap.simulate.session.simulate_session``) into
   ``DIR/session`` and lay its take out as plain footage in ``DIR/footage``: a folder of
   numbered images per camera, one camera as an MP4 video, and the clean plates as
   ``background/<cam>.png`` (what ``studiocap ingest`` reads), or as short videos of the
   empty studio (``--plates video``: ``background/<cam>.avi``), or none at all
   (``--plates none``: the importer then estimates each plate from the take);
2. import it (``ingest.importer.import_footage``) into ``DIR/take`` with the *true*
   rig of ``truth/rig.toml``, applying its colour transforms so that all cameras see the
   same colours, extracting silhouettes by background subtraction (Sect. 4) and cleaning
   them to the person through the rig; ``--range A:B`` imports source frames A..B-1 only;
3. print, per camera, the mean IoU of the extracted silhouettes against the exact ones,
   and how far the clean plates are from the studio's true colours before and after the
   colour transforms.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np

from ingest.importer import import_footage
from ingest.take import Take
from studiocap.simulate.session import simulate_session
from toolkit.rig_file import read_rig
from toolkit.scene import StudioRenderer

__all__ = ["make_footage", "silhouette_iou_per_camera", "plate_color_error", "main"]


def make_footage(session: Path, footage: Path, *, video_camera: str | None = None, plates: str = "png") -> list[str]:
    """Copy a simulated take into the footage layout; ``video_camera`` becomes ``<cam>.mp4``.

    ``plates``: 'png' copies the clean plates, 'video' films each as 6 noisy frames of
    ``background/<cam>.avi`` (Motion-JPEG), 'none' leaves them out.
    """
    take = Take.open(session / "take")
    footage.mkdir(parents=True, exist_ok=True)
    if plates == "png":
        shutil.copytree(session / "take" / "background", footage / "background", dirs_exist_ok=True)
    elif plates == "video":
        (footage / "background").mkdir(exist_ok=True)
        rng = np.random.default_rng(0)
        for cam in take.cameras:
            plate = take.background(cam).astype(float)
            vw = cv2.VideoWriter(str(footage / "background" / f"{cam}.avi"), cv2.VideoWriter_fourcc(*"MJPG"),
                                 take.fps, tuple(take.rig[cam].size))
            for _ in range(6):
                noisy = np.clip(plate + rng.normal(0, 2.0, plate.shape), 0, 255).astype(np.uint8)
                vw.write(cv2.cvtColor(noisy, cv2.COLOR_RGB2BGR))
            vw.release()
    for cam in take.cameras:
        if cam == video_camera:
            w, h = take.rig[cam].size
            vw = cv2.VideoWriter(str(footage / f"{cam}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), take.fps, (w, h))
            for _, rgb in take.iter_images(cam):
                vw.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            vw.release()
        else:
            (footage / cam).mkdir(exist_ok=True)
            for f in take.frame_indices(cam):  # other software's names: img_1.png, img_2.png, ...
                shutil.copy(take.image_path(cam, f), footage / cam / f"img_{f + 1}.png")
    return take.cameras


def silhouette_iou_per_camera(take_dir: Path, truth_dir: Path) -> dict[str, float]:
    """Mean IoU over frames of the take's masks against ``truth/masks``, per camera.

    A take of a frame range (``source_frames`` in ``take.toml``) is compared with the
    truth of its source frames."""
    take = Take.open(take_dir)
    out = {}
    for cam in take.cameras:
        ious = []
        for f in range(take.frames):
            m = take.mask(cam, f)
            if m is None:
                continue
            src = f + int(take.metadata.get("source_frames", [0])[0])  # a take of a frame range
            t = cv2.imread(str(truth_dir / "masks" / cam / f"{src:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            ious.append((m & t).sum() / max((m | t).sum(), 1))
        out[cam] = float(np.mean(ious)) if ious else float("nan")
    return out


def plate_color_error(take_dir: Path, rig_path: Path) -> float:
    """Mean absolute difference [levels] of the take's clean plates from the studio's true colours.

    The true colours are the noise-free render of the empty studio
    (``toolkit.scene.StudioRenderer.clean_plate``) for the rig at ``rig_path``.
    """
    take = Take.open(take_dir)
    renderer = StudioRenderer(read_rig(rig_path))
    errs = [np.abs(take.background(c).astype(float) - renderer.clean_plate(c)).mean() for c in take.cameras]
    return float(np.mean(errs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Import simulated footage into a take and check its silhouettes.")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--video-camera", default="c0", help="camera written as an MP4 video ('' for none)")
    ap.add_argument("--plates", choices=("png", "video", "none"), default="png",
                    help="clean plates as images, as videos of the empty studio, or none (estimated from the take)")
    ap.add_argument("--range", default=None, metavar="A:B", help="import source frames A..B-1 only")
    a = ap.parse_args(argv)
    session, footage, take = a.out / "session", a.out / "footage", a.out / "take"
    simulate_session(session, actor="template", n_frames=a.frames, size=(a.size, a.size), n_cameras=a.cameras, init_frames=4,
                     calibration_frames=0, overwrite=True)
    make_footage(session, footage, video_camera=a.video_camera or None, plates=a.plates)
    first = int(a.range.split(":")[0] or 0) if a.range else 0
    s = import_footage(footage, session / "truth" / "rig.toml", take, apply_color=True, frames=a.range,
                       init_frames=range(max(0, 4 - first)), overwrite=True,
                       background="take" if a.plates == "none" else "plate",
                       progress=lambda line: print(line, file=sys.stderr))
    ious = silhouette_iou_per_camera(take, session / "truth")
    print(f"imported {s.frames} frames of {len(s.cameras)} cameras into {take}, "
          f"{sum(map(len, s.dropped.values()))} dropped")
    for cam, v in ious.items():
        print(f"  {cam}: mean silhouette IoU {v:.4f}")
    for line in s.warnings:
        print(f"  warning: {line}")
    before = plate_color_error(session / "take", session / "truth" / "rig.toml")
    after = plate_color_error(take, session / "truth" / "rig.toml")
    print(f"clean plates differ from the true studio colours by {before:.1f} levels before, "
          f"{after:.1f} after the colour transforms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
