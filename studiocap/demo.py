"""``studiocap demo``: the whole pipeline on the embedded default.

simulate a studio session (calibration footage and a take of a moving actor, 8
cameras) -> calibrate the rig from the board footage (intrinsics, extrinsics, colour)
-> ingest the take's footage with the calibrated rig (colour transforms applied,
silhouettes by background subtraction) -> silhouette fit (Sect. 6) -> dynamic
refinement (Sect. 7) -> an HTML report with pictures and the accuracy against the
simulation's ground truth.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from toolkit.checks import Progress
from toolkit.fileio import check_output_location

if TYPE_CHECKING:
    from studiocap.reconstruct import FitConfig


__all__ = ["DEMO_ENTRIES", "DemoConfig", "demo_actor", "run_demo"]

#: What a demo writes into its output folder (a rerun replaces these, and only these).
DEMO_ENTRIES = ("session", "rig.toml", "calibration", "footage", "take", "recon", "report.html", "figures", "demo.json",
                "viewer")


@dataclass(frozen=True)
class DemoConfig:
    """Sizes of the demo; :meth:`default` (<= 10 min on 2 cores) and :meth:`quick` (<= 2 min)."""

    frames: int = 24
    init_frames: int = 8
    size: tuple[int, int] = (384, 384)
    cameras: int = 8
    calibration_frames: int = 40
    resolution: int = 24
    seed: int = 0
    motion: str = "both"
    actor: str = "base-mesh"  # the independent actor; the template where its mesh is absent
    fit: FitConfig | None = None  # None = FitConfig's defaults

    @classmethod
    def default(cls) -> "DemoConfig":
        return cls()

    @classmethod
    def quick(cls) -> "DemoConfig":
        from studiocap.reconstruct import FitConfig

        fit = FitConfig(skeleton_iterations=2, stc_iterations=1, k=3, ffd_evals=100)
        return cls(frames=12, init_frames=4, size=(320, 320), calibration_frames=40, resolution=16, fit=fit)


def run_demo(
    out: str | os.PathLike,
    *,
    config: DemoConfig | None = None,
    progress: Progress | None = None,
) -> Path:
    """Run the demo into ``out``; returns the path of ``report.html``.

    Layout written: ``out/session/`` (the simulated ``take/``, ``calibration/``,
    ``truth/``), ``out/rig.toml`` (the calibrated rig) and ``out/calibration/`` (its
    report), ``out/take/`` (the ingested take, with masks), ``out/recon/`` (the
    reconstruction output of FORMATS.md), ``out/report.html`` with ``out/figures/``.
    ``progress`` receives one line per step (default: none).
    """
    from calib.boards import read_board
    from calib.pipeline import calibrate_images
    from ingest.importer import import_footage
    from studiocap.reconstruct import reconstruct_take
    from studiocap.simulate.session import simulate_session
    from toolkit.rig_file import write_rig

    cfg = config or DemoConfig.default()
    say = progress or (lambda _m: None)
    out = check_output_location(out, {})  # not the filesystem root
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in DEMO_ENTRIES and not p.name.startswith("."))
        if foreign:
            raise ValueError(f"{out}: holds {', '.join(foreign[:5])}{', ...' if len(foreign) > 5 else ''}, which is not "
                             "a demo's; give an empty or new folder (a demo replaces only its own entries)")
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    # 1. the simulated studio session ------------------------------------------
    t = time.perf_counter()
    actor = demo_actor(cfg.actor, say=say)
    say(f"demo [1/5] simulating a studio session: {cfg.cameras} cameras {cfg.size[0]}x{cfg.size[1]}, "
        f"{cfg.frames} frames, the {actor} actor")
    session = simulate_session(
        out / "session", n_frames=cfg.frames, size=cfg.size, seed=cfg.seed, n_cameras=cfg.cameras,
        motion=cfg.motion, actor=actor, resolution=cfg.resolution, calibration_frames=cfg.calibration_frames,
        init_frames=cfg.init_frames, board="charuco",
        overwrite=True, progress=say,
    )
    timings["simulate"] = time.perf_counter() - t

    # 2. calibration from the board footage; the world frame from the board laid on
    #    the floor at the origin in frame 0 (see studiocap.simulate.boards.board_poses)
    t = time.perf_counter()
    say("demo [2/5] calibrating the rig from the board footage")
    board = read_board(session.calibration / "board.toml")
    calibration = calibrate_images(session.calibration, board, color=True, progress=say,
                                   world=("board", 0))
    rig = calibration.rig
    write_rig(rig, out / "rig.toml")
    timings["calibrate"] = time.perf_counter() - t

    # 3. ingest: footage + calibrated rig -> take with colour applied and masks --
    t = time.perf_counter()
    say("demo [3/5] ingesting the footage: colour transforms, background subtraction")
    source = _footage_folder(session.take, out / "footage")
    imported = import_footage(source, rig, out / "take", apply_color=True, masks=True,
                              init_frames=session.init_frames, overwrite=True, progress=say)
    timings["ingest"] = time.perf_counter() - t

    # 4. reconstruction -----------------------------------------------------------
    t = time.perf_counter()
    say("demo [4/5] reconstructing shape and motion")
    result = reconstruct_take(imported.take, out / "recon", overlays=True, config=cfg.fit, progress=say)
    timings["reconstruct"] = time.perf_counter() - t

    # 5. report --------------------------------------------------------------------
    say("demo [5/5] writing the report")
    from studiocap.demo_report import write_demo_report

    timings["total"] = time.perf_counter() - t_all
    report = write_demo_report(out, session=session, calibration=calibration, imported=imported,
                               result=result, timings_s=timings)
    say(f"demo: done in {timings['total']:.0f} s; report: {report}")
    return report


def demo_actor(name: str, *, say: Progress | None = None) -> str:
    """The actor the demo films: ``name``, or ``'template'`` when ``name`` is
    ``'base-mesh'`` and its mesh (``../shared/data/actors``, or ``$STUDIOCAP_ACTORS_DIR``)
    is absent, which ``say`` is told (the demo runs anywhere; ``simulate`` refuses instead)."""
    from studiocap.simulate.actors.base_mesh import BASE_MESH_FILE, actors_dir

    if name == "base-mesh" and not (actors_dir() / BASE_MESH_FILE).is_file():
        if say is not None:
            say(f"demo: the base-mesh actor's mesh {actors_dir() / BASE_MESH_FILE} is absent; "
                "filming the body model's own template actor instead (an identity test)")
        return "template"
    return name


def _footage_folder(take: Path, dst: Path) -> Path:
    """A footage folder in the layout ``studiocap ingest`` reads (``<cam>/`` and
    ``background/<cam>.png``), made of links into the simulated take."""
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for cam in sorted(p for p in (take / "images").iterdir() if p.is_dir()):
        os.symlink(cam.resolve(), dst / cam.name, target_is_directory=True)
    os.symlink((take / "background").resolve(), dst / "background", target_is_directory=True)
    return dst
