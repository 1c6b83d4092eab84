"""Tests of ``studiocap export`` and ``studiocap view`` on the command line."""

from __future__ import annotations

import pytest

from studiocap.cli import main
from studiocap.commands.export import guess_format


@pytest.mark.parametrize("name, fmt", [("a.glb", "glb"), ("a.usda", "usd"), ("a.usdc", "usd"), ("a.bvh", "bvh"),
                                       ("a.trc", "trc"), ("a.abc", "abc"), ("kp", "keypoints3d")])
def test_guess_format(name, fmt):
    assert guess_format(name) == fmt


@pytest.mark.parametrize("fmt, name", [("glb", "p.glb"), ("usd", "p.usda"), ("bvh", "p.bvh"), ("trc", "p.trc"),
                                       ("keypoints3d", "kp")])
def test_export_each_format(recon, tmp_path, capsys, fmt, name):
    if fmt == "usd":
        pytest.importorskip("pxr", reason="usd-core is not installed")
    target = tmp_path / "sub" / name
    assert main(["export", str(recon), "--format", fmt, "--out", str(target)]) == 0
    assert target.exists()
    assert f"{fmt}, 6 frames" in capsys.readouterr().err


def test_bad_input_exits_2(recon, tmp_path, capsys):
    assert main(["export", str(tmp_path / "absent"), "--out", str(tmp_path / "p.glb")]) == 2
    assert "no such reconstruction output folder" in capsys.readouterr().err
    assert main(["export", str(recon), "--out", str(tmp_path / "p.fbx")]) == 2
    assert "cannot tell the format" in capsys.readouterr().err


def test_view_writes_the_page(recon, tmp_path, capsys):
    from studiocap.export.viewer import three_dir

    try:
        three_dir()
    except OSError as exc:
        pytest.skip(f"three.js is not installed: {exc}")
    assert main(["view", str(recon), "--out", str(tmp_path / "v"), "--no-open"]) == 0
    assert (tmp_path / "v" / "index.html").is_file()
    assert str(tmp_path / "v" / "index.html") in capsys.readouterr().out


def test_a_gap_is_warned_of_where_the_format_fills_it(recon, tmp_path, capsys):
    import json
    import shutil

    gap = tmp_path / "gap"
    shutil.copytree(recon, gap)
    for sub in ("meshes", "meshes_stc"):
        (gap / sub / "000002.ply").unlink()
    doc = json.loads((gap / "poses.json").read_text())
    doc["frames"] = [f for f in doc["frames"] if f["frame"] != 2]
    (gap / "poses.json").write_text(json.dumps(doc))
    assert main(["export", str(gap), "--out", str(tmp_path / "p.bvh")]) == 0
    err = capsys.readouterr().err
    assert "lacks frame(s) 2; bvh has one frame rate" in err and "a copy of the frame before" in err
    assert main(["export", str(gap), "--out", str(tmp_path / "p.glb")]) == 0
    assert "warning" not in capsys.readouterr().err  # glTF keeps each frame's time


def test_every_format_puts_a_frame_at_the_same_time(tmp_path):
    """A reconstruction of frames 3:5: glTF, TRC, Alembic and USD place frame f at f / fps."""
    import shutil

    import pytest

    from studiocap.export import read_performance
    from studiocap.export.gltf import read_glb, write_glb
    from studiocap.export.sample import write_sample_output
    from studiocap.export.trc import read_trc, write_trc

    out = write_sample_output(tmp_path / "all", frames=5, resolution=12, rng=3)
    sub = tmp_path / "sub"
    shutil.copytree(out, sub)
    import json

    doc = json.loads((sub / "poses.json").read_text())
    doc["frames"] = [f for f in doc["frames"] if f["frame"] >= 3]
    (sub / "poses.json").write_text(json.dumps(doc))
    for d in ("meshes", "meshes_stc"):
        for f in (0, 1, 2):
            (sub / d / f"{f:06d}.ply").unlink()
    perf = read_performance(sub, fps=25.0)
    assert list(perf.frames) == [3, 4]
    write_glb(perf, tmp_path / "p.glb")
    assert read_glb(tmp_path / "p.glb").times == pytest.approx([3 / 25, 4 / 25])
    write_trc(perf, tmp_path / "p.trc")
    assert read_trc(tmp_path / "p.trc")[1] == pytest.approx([3 / 25, 4 / 25])
    from studiocap.export.usd import read_usd, write_usd

    write_usd(perf, tmp_path / "p.usda")
    assert read_usd(tmp_path / "p.usda")[0] == pytest.approx([3, 4])  # time codes, 25 per second
