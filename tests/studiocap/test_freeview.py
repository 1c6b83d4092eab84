"""Tests of studiocap.freeview and ``studiocap render``: free-viewpoint video of an output.

The reconstruction here is the simulated session's own true surface (``truth/meshes``
copied into an output folder): exact geometry, so what is measured is the texturing
and the files, not the fit.
"""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from studiocap.cli import main
from studiocap.freeview import evaluate_hidden_views, orbit_cameras, output_frames
from studiocap.simulate.session import simulate_session
from toolkit.rig_file import read_rig


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("freeview")
    simulate_session(root / "sim", actor="template", n_frames=2, size=(128, 128), init_frames=1, calibration_frames=0,
                     hidden_cameras=1, seed=3)
    out = root / "out"
    shutil.copytree(root / "sim" / "truth" / "meshes", out / "meshes")
    return root / "sim", out


def test_render_command_writes_rgba_images_and_videos(session, tmp_path, capsys):
    sim, out = session
    dest = tmp_path / "views"
    rc = main(["render", str(out), "--take", str(sim / "take"), "--rig", str(sim / "truth" / "hidden" / "rig.toml"),
               "--out", str(dest), "--orbit", "3", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    hidden = read_rig(sim / "truth" / "hidden" / "rig.toml").names
    for cam in hidden + ["orbit000", "orbit001", "orbit002"]:
        files = sorted((dest / cam).glob("*.png"))
        assert [p.name for p in files] == ["000000.png", "000001.png"]
        im = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
        assert im.shape == (128, 128, 4) and im[..., 3].max() == 255 and im[..., 3].min() == 0
        cap = cv2.VideoCapture(str(dest / f"{cam}.mp4"))
        assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 2
    assert (dest / "turntable.mp4").is_file()
    assert "2 frame(s) in 4 view(s)" in capsys.readouterr().out


@pytest.mark.slow  # a Dask cluster of two workers: its file is scheduled first
def test_render_on_workers_writes_the_same_images(session, tmp_path, capsys):
    """``render --workers 2``: one task per frame on a LocalCluster, the same PNGs as in
    this process, the turntable too, and no rig file left behind."""
    sim, out = session
    args = [str(out), "--take", str(sim / "take"), "--rig", str(sim / "truth" / "hidden" / "rig.toml"), "--orbit", "2",
            "--quiet"]
    assert main(["render", *args, "--out", str(tmp_path / "one")]) == 0
    assert main(["render", *args, "--out", str(tmp_path / "two"), "--workers", "2"]) == 0, capsys.readouterr().err
    assert "on 2 worker(s)" in capsys.readouterr().out
    pngs = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*.png"))
    assert len(pngs) == 2 * 3
    for rel in pngs:
        a = cv2.imread(str(tmp_path / "one" / rel), cv2.IMREAD_UNCHANGED)
        b = cv2.imread(str(tmp_path / "two" / rel), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(a, b), rel
    assert (tmp_path / "two" / "turntable.mp4").is_file() and not (tmp_path / "two" / ".views.toml").exists()


def test_hidden_camera_figures_on_the_true_surface(session):
    sim, out = session
    figs = evaluate_hidden_views(out, sim / "take", sim / "truth")
    assert len(figs.per_frame) == 2
    # The person covers about 300 pixels of the 128 px hidden view: one pixel is 0.3 % of
    # the IoU (0.969-0.996 over the template actor's shapes of seeds 3-5).
    assert figs.mean["mask_iou"] > 0.95
    assert figs.mean["psnr_box_db"] > 24.0  # 128 px, sensor noise and a lit actor
    assert figs.mean["ssim_box"] > 0.8
    # the whole-image protocol counts the empty background too: the higher figure
    assert figs.mean["psnr_image_db"] > figs.mean["psnr_box_db"]


def test_orbit_cameras_circle_the_actor():
    from toolkit.camera import look_at

    rig = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 2.0], [0, 0, 1], size=(64, 48), focal_px=50)
           for i, a in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False))]
    cams = orbit_cameras(rig, [0.5, 0, 1], 6, size=(128, 96))
    assert [c.name for c in cams][:2] == ["orbit000", "orbit001"]
    for c in cams:
        assert c.size == (128, 96)
        assert c.K[0, 0] == pytest.approx(100.0)
        assert c.centre[2] == pytest.approx(2.0)
        np.testing.assert_allclose(c.project(np.array([[0.5, 0, 1.0]])), [[63.5, 47.5]], atol=1e-6)


def test_bad_input_is_one_line(session, tmp_path, capsys):
    sim, out = session
    assert main(["render", str(out), "--take", str(sim / "take"), "--out", str(tmp_path / "x")]) == 2
    assert "give --rig" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no such folder"):
        output_frames(tmp_path / "nothing")
    with pytest.raises(ValueError, match="no meshes in frames 5:9"):
        output_frames(out, frames=(5, 9))


def test_evaluate_command_reports_the_hidden_camera_renders(session, tmp_path, capsys):
    import json

    sim, out = session
    shutil.copy(sim / "truth" / "poses.json", out / "poses.json")
    rc = main(["evaluate", str(out), "--truth", str(sim / "truth"), "--json", str(tmp_path / "e.json"),
               "--no-silhouettes"])
    assert rc == 0, capsys.readouterr().err
    assert "free viewpoint, refined, hidden cameras: PSNR" in capsys.readouterr().out
    doc = json.loads((tmp_path / "e.json").read_text())
    fv = doc["free_viewpoint"]["refined"]["mean"]
    assert fv["mask_iou"] > 0.95 and fv["psnr_box_db"] > 24.0  # 300 person pixels, as above


def test_frame_views_subtract_the_background_where_the_take_has_no_masks(session):
    from ingest.take import Take
    from studiocap.freeview import frame_views
    from toolkit.fileio import read_image
    from toolkit.mesh import read_mesh

    sim, out = session
    take = Take.open(sim / "take")
    mesh = read_mesh(out / "meshes" / "000000.ply")
    cams, images, masks = frame_views(take, 0, take.rig, mesh.V)
    assert [c.name for c in cams] == take.rig.names and masks is not None
    for c, m in zip(cams, masks):
        true = read_image(sim / "truth" / "masks" / c.name / "000000.png", grey=True) > 127
        assert (m & true).sum() / (m | true).sum() > 0.9
    assert frame_views(take, 0, take.rig, silhouettes=False)[2] is None


def test_frame_views_read_the_silhouettes_the_reconstruction_kept(session, tmp_path):
    from ingest.take import Take
    from studiocap.freeview import frame_views
    from studiocap.scaleout import write_frame_silhouettes

    sim, out = session
    take = Take.open(sim / "take")
    kept = [np.zeros((c.height, c.width), bool) for c in take.rig]
    for i, m in enumerate(kept):
        m[10 + i:60, 20:70] = True
    write_frame_silhouettes(tmp_path, 1, take.rig.names, kept)
    cams, _, masks = frame_views(take, 1, take.rig, out_dir=tmp_path)
    assert masks is not None and all(np.array_equal(a, b) for a, b in zip(masks, kept))
    # a frame without kept silhouettes: background subtraction, as without out_dir
    _, _, other = frame_views(take, 0, take.rig, out_dir=tmp_path)
    assert other is not None and not any(np.array_equal(a, b) for a, b in zip(other, kept))


def test_render_atlas_writes_textured_meshes_per_frame(session, tmp_path, capsys):
    pytest.importorskip("xatlas", reason="texture atlases need xatlas (the export extra)")
    sim, out = session
    dest = tmp_path / "views"
    rc = main(["render", str(out), "--take", str(sim / "take"), "--out", str(dest), "--atlas", "--atlas-size", "128",
               "--frames", "1:2", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.name for p in (dest / "atlas").iterdir()) == ["000001.glb", "000001.mtl", "000001.obj",
                                                                   "000001.png"]
    im = cv2.imread(str(dest / "atlas" / "000001.png"))
    assert im.shape[2] == 3 and (im.max(axis=2) > 0).mean() > 0.3  # colours baked into the charts
    assert "1 texture atlas(es)" in capsys.readouterr().out
    assert main(["render", str(out), "--take", str(sim / "take"), "--out", str(dest), "--atlas",
                 "--atlas-size", "8"]) == 2
    assert "--atlas-size must be between 64 and 8192" in capsys.readouterr().err
