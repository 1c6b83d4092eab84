"""Shared fixtures: paths to ../shared data (skipped, saying why, where it is absent), and
small simulated footage that several test modules read (written once per session)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("STUDIOCAP_SHARED", ROOT.parent / "shared"))


def pytest_collection_modifyitems(config, items):
    """Files holding a test marked ``slow`` first, the rest after, each in collection order.

    With ``-n 2 --dist loadfile --no-loadscope-reorder`` (pyproject.toml) the workers take
    whole files in this order: the long end-to-end files start at once and the many short
    ones fill in behind them, so both workers end at about the same time (xdist's own
    reordering by number of tests put single-test files of minutes at the very end).
    """
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)  # stable: the order within stays


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def opencv_chessboard_dir() -> Path:
    """OpenCV's real chessboard photos, read in place from ../shared (never copied)."""
    d = SHARED / "data" / "opencv-chessboard"
    if not (d / "left01.jpg").is_file():
        pytest.skip(f"real chessboard images not found at {d} (they live in ../shared, absent from a user's clone)")
    return d


@pytest.fixture(scope="session")
def check_layout():
    """Run ``../shared/tools/check_layout.py KIND DIR [extra...]`` and assert it finds no problem.

    Where ``../shared`` is absent (a user's clone) the call skips the rest of the test,
    saying why; what the test checked before the call has run.
    """
    import subprocess
    import sys

    tool = SHARED / "tools" / "check_layout.py"

    def run(kind: str, path, *extra: str) -> str:
        if not tool.is_file():
            pytest.skip(f"the shared layout checker {tool} is absent (it lives in ../shared)")
        r = subprocess.run([sys.executable, str(tool), kind, str(path), *extra], capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr
        return r.stdout

    return run


@pytest.fixture(scope="session")
def small_calibration_footage(tmp_path_factory):
    """Board footage of three neighbouring studio cameras at 400 px, 36 frames, with colour
    responses (``studiocap.simulate.boards.write_calibration_footage``), written once.

    Returns ``(true_rig, folder)``; ``folder`` holds ``<cam>/`` image folders and
    ``board.toml``. Tests read it and never write into it (copy it to change it). Written
    once for all workers (``shared_once``).
    """
    from studiocap.simulate.boards import write_calibration_footage
    from studiocap.simulate.rig import color_responses, studio_rig

    rig = studio_rig(size=(400, 400)).subset(["c0", "c1", "c2"])

    def make(d: Path) -> None:
        write_calibration_footage(d / "calibration", rig, n_frames=36, color_responses=color_responses(3), rng=2)

    return rig, shared_once(tmp_path_factory, "calibration_footage", make) / "calibration"


def shared_once(tmp_path_factory, name: str, make) -> Path:
    """Build ``make(folder)`` once for the whole run, across the pytest-xdist workers.

    Every worker builds session fixtures on its own; this one writes into the base
    temporary folder that all workers share, under a file lock (the pattern of the
    pytest-xdist docs), so the first worker to ask builds it and the others read it.
    Returns the folder. Tests read it and never write into it.
    """
    from filelock import FileLock

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # shared by the workers of this run
    folder = root / name
    with FileLock(str(root / f"{name}.lock")):
        if not (folder / ".complete").is_file():
            import shutil

            shutil.rmtree(folder, ignore_errors=True)
            make(folder)
            (folder / ".complete").touch()
    return folder


@pytest.fixture(scope="session")
def keypoint_session(tmp_path_factory) -> Path:
    """A simulated session of the template actor for 2D keypoint detection: 8 cameras at
    384 px, 2 frames, no calibration footage and no hidden camera (``studiocap simulate``),
    written once for all workers. Returns the session folder (``take/``, ``truth/``)."""
    from studiocap.cli import main

    def make(d: Path) -> None:
        assert main(["simulate", "--actor", "template", "--out", str(d), "--frames", "2", "--size", "384x384",
                     "--calibration-frames", "0", "--hidden-cameras", "0", "--quiet"]) == 0

    return shared_once(tmp_path_factory, "keypoint_session", make)


@pytest.fixture(scope="session")
def tiny_reconstruction(tmp_path_factory):
    """One refined reconstruction (with overlays) of the tiny 3-frame take without masks of
    ``tests/studiocap/test_reconstruct.py`` (``write_take(n=3, masks=False)``, ``TINY``),
    built once for all workers and read by the tests of its outputs and of resuming.

    Returns ``(folder, result, lines, calls, true_poses)``: ``folder/take`` and
    ``folder/out``, the :class:`ReconstructResult`, the progress lines, the frames whose
    silhouettes were extracted (``studiocap.silhouettes.frame_silhouettes``, counted) and
    the true poses. Tests read the folders and never write into them (copy them to change them).
    """
    import pickle

    def make(d: Path) -> None:
        import studiocap.silhouettes as rec
        from studiocap.reconstruct import reconstruct_take
        from tests.studiocap.test_reconstruct import TINY, write_take

        _, _, poses = write_take(d / "take", n=3, masks=False)
        lines, calls = [], []
        real = rec.frame_silhouettes

        def counted(tk, f):
            calls.append(f)
            return real(tk, f)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(rec, "frame_silhouettes", counted)
            res = reconstruct_take(d / "take", d / "out", refine=True, overlays=True, config=TINY, progress=lines.append)
        (d / "result.pickle").write_bytes(pickle.dumps((res, lines, calls, poses)))

    d = shared_once(tmp_path_factory, "tiny_reconstruction", make)
    return (d, *pickle.loads((d / "result.pickle").read_bytes()))


def run_example(name: str, argv: list[str]):
    """``main(argv)`` of ``examples/<name>.py`` in this process; returns ``(what main
    returned, what it printed)``."""
    import contextlib
    import importlib.util
    import io

    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        result = mod.main(argv)
    return result, buf.getvalue()


@pytest.fixture(scope="session")
def scaleout_example_run(tmp_path_factory):
    """``examples/scaleout_reconstruct.py --workers 2 --frames 3`` run once for all workers:
    a tiny session (4 cameras at 64 px) reconstructed serially and as tasks on a two-worker
    LocalCluster, read by the example's test and by tests/studiocap/test_scaleout_reconstruct.py.
    The run holds port 8787 (Dask's default dashboard port) while it starts its cluster and
    keeps the warnings it raised.

    Returns ``(folder, exit_code, stdout)``: ``folder/sim``, ``folder/serial``,
    ``folder/tasks`` (the cluster's output) and ``folder/warnings.json`` (the warnings'
    messages). Tests read it and never write into it.
    """

    def make(d: Path) -> None:
        import json
        import socket
        import warnings

        s = socket.socket()
        try:
            s.bind(("127.0.0.1", 8787))
            s.listen()
        except OSError:
            pass  # something holds 8787 already: the same situation
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                rc, out = run_example("scaleout_reconstruct", ["--out", str(d), "--workers", "2", "--frames", "3"])
        finally:
            s.close()
        (d / "warnings.json").write_text(json.dumps([str(w.message) for w in caught]))
        (d / "run.txt").write_text(f"{rc}\n{out}")

    d = shared_once(tmp_path_factory, "scaleout_example", make)
    rc, out = (d / "run.txt").read_text().split("\n", 1)
    return d, int(rc), out


@pytest.fixture(scope="session")
def keypoint_take_run(tmp_path_factory):
    """The 3-frame take of tests/studiocap/test_reconstruct.py (``write_take()``, masks) with
    COCO keypoints projected from the true joints (``write_keypoints`` of
    test_reconstruct_keypoints.py), reconstructed from them once for all workers by
    ``examples/reconstruct_from_any_pose.py --quick`` (no refinement, overlays).

    Returns ``(folder, model, shape, true_poses, stdout)``: ``folder/take``, ``folder/kp``
    and ``folder/out``. Read by that example's test and by test_reconstruct_keypoints.py;
    tests never write into it.
    """
    import pickle

    def make(d: Path) -> None:
        from tests.studiocap.test_reconstruct import write_take
        from tests.studiocap.test_reconstruct_keypoints import write_keypoints

        model, shape, poses = write_take(d / "take")
        write_keypoints(d / "kp", d / "take", model, shape, poses)
        _, out = run_example("reconstruct_from_any_pose",
                             [str(d / "take"), "--out", str(d / "out"), "--keypoints", str(d / "kp"), "--quick"])
        (d / "run.pickle").write_bytes(pickle.dumps((model.resolution, shape, poses, out)))

    from toolkit.body.model import BodyModel

    d = shared_once(tmp_path_factory, "keypoint_take_run", make)
    resolution, shape, poses, out = pickle.loads((d / "run.pickle").read_bytes())
    return d, BodyModel(resolution=resolution), shape, poses, out
