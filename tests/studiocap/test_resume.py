"""An interrupted reconstruction: the marker, the refusal, and ``--resume`` after a SIGKILL.

A tiny take (the one of test_reconstruct.py) is reconstructed once without interruption,
and once in a child process that is killed with SIGKILL as soon as its first frame is
refined; resuming that output must give the same files as the uninterrupted run.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from studiocap.reconstruct import reconstruct_take
from toolkit.mesh import read_mesh

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

_spec = importlib.util.spec_from_file_location("_tiny", Path(__file__).with_name("test_reconstruct.py"))
_tiny = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tiny)
TINY = _tiny.TINY


@pytest.fixture(scope="module")
def take(tiny_reconstruction):
    return tiny_reconstruction[0] / "take"  # tests/conftest.py: write_take(n=3, masks=False)


@pytest.fixture(scope="module")
def uninterrupted(tiny_reconstruction):
    return tiny_reconstruction[0] / "out"  # the same take reconstructed with TINY, refined


def _same_output(a: Path, b: Path) -> None:
    for sub in ("meshes", "meshes_stc"):
        names = sorted(p.name for p in (a / sub).glob("*.ply"))
        assert names == sorted(p.name for p in (b / sub).glob("*.ply"))
        for n in names:
            np.testing.assert_allclose(read_mesh(a / sub / n).V, read_mesh(b / sub / n).V, atol=1e-9, rtol=0)
    pa, pb = (json.loads((d / "poses.json").read_text()) for d in (a, b))
    assert pa == pb
    assert (a / "body.json").read_text() == (b / "body.json").read_text()


def test_sigkill_then_resume_gives_the_uninterrupted_output(take, uninterrupted, tmp_path):
    out = tmp_path / "killed"
    code = textwrap.dedent(f"""
        import importlib.util, sys
        spec = importlib.util.spec_from_file_location("_tiny", {str(Path(__file__).with_name("test_reconstruct.py"))!r})
        m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)
        from studiocap.reconstruct import reconstruct_take
        reconstruct_take({str(take)!r}, {str(out)!r}, config=m.TINY)
    """)
    child = subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[2])
    work = out / ".work" / "refine"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and child.poll() is None:
        if work.is_dir() and any(p.suffix == ".npz" for p in work.iterdir()):
            break
        time.sleep(0.01)
    assert child.poll() is None, "the run ended before it could be killed"
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    assert json.loads((out / ".work" / "run.json").read_text())["state"] == "running"
    assert not (out / "report.json").exists()

    # without --resume the interrupted output is refused, not silently mixed
    with pytest.raises(ValueError, match="interrupted reconstruction"):
        reconstruct_take(take, out, config=TINY)
    lines = []
    reconstruct_take(take, out, config=TINY, resume=True, progress=lines.append)
    assert any("resuming" in line for line in lines)
    assert json.loads((out / "report.json").read_text())["resumed_fit"] is True
    assert json.loads((out / ".work" / "run.json").read_text())["state"] == "done"
    _same_output(out, uninterrupted)


def test_resume_of_another_run_is_refused(take, uninterrupted, tmp_path):
    import shutil

    out = tmp_path / "other"
    shutil.copytree(uninterrupted, out)
    (out / ".work" / "run.json").write_text(json.dumps({"state": "running", "key": "someone-else"}))
    with pytest.raises(ValueError, match="another take, frames or options"):
        reconstruct_take(take, out, config=TINY, resume=True)


def test_a_rig_with_z_down_is_refused_before_any_fit(take, tmp_path):
    import shutil
    from dataclasses import replace

    from toolkit.camera import Rig
    from toolkit.rig_file import read_rig, write_rig

    flipped = tmp_path / "take"
    shutil.copytree(take, flipped)
    rig = read_rig(flipped / "rig.toml")
    F = np.diag([1.0, -1.0, -1.0])  # the same cameras in a world turned upside down
    write_rig(Rig(tuple(replace(c, R=c.R @ F) for c in rig)), flipped / "rig.toml")
    with pytest.raises(ValueError, match=r"rig.toml: .*\+Z up"):
        reconstruct_take(flipped, tmp_path / "out", config=TINY)
