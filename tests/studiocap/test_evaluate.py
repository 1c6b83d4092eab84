"""Accuracy figures against the truth: surface error and joint error on hand-made cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studiocap.evaluate import REQUIRED_JOINTS, joint_errors, read_poses_json, surface_error
from toolkit.mesh import icosphere


def test_surface_error_of_a_sphere_against_a_larger_sphere():
    inner = icosphere(4, 1.0)
    outer = icosphere(4, 1.01)
    se = surface_error(inner.V, inner.F, outer.V, outer.F)
    # every true vertex is 1 cm from the reconstruction, up to the facets' sagitta
    assert se.mean == pytest.approx(0.01, abs=5e-4)
    assert se.recon_to_truth == pytest.approx(0.01, abs=5e-4)
    assert se.exposed.all() and not se.detail.any()
    assert np.isnan(se.mean_detail)


def test_surface_error_splits_detail_and_ignores_hidden_vertices():
    a = icosphere(3, 1.0)
    b = icosphere(3, 1.0, centre=(1.5, 0.0, 0.0))
    V = np.vstack([a.V, b.V])
    F = np.vstack([a.F, b.F + len(a.V)])
    bump = np.zeros(len(V))
    top = V[:, 2] > 0.9  # detail on the tops of both spheres
    bump[top] = 0.005
    V_true = V + bump[:, None] * np.array([0.0, 0.0, 1.0])
    se = surface_error(V, F, V_true, F, V_true_nodetail=V)
    assert se.detail.sum() == top.sum()
    assert se.mean_elsewhere == pytest.approx(0.0, abs=1e-6)
    assert 0.003 < se.mean_detail <= 0.005 + 1e-6
    assert (~se.exposed).sum() > 0


def _poses(values):
    joints = list(REQUIRED_JOINTS) + ["root"]
    return {"format": "studiocap-poses/1", "params": [f"p{i}" for i in range(35)], "joints": joints,
            "frames": [{"frame": f, "values": [0.0] * 35, "positions": P.tolist()} for f, P in values.items()]}


def test_joint_errors_by_hand():
    P = np.zeros((14, 3))
    Q = P.copy()
    Q[:13, 0] = 0.02  # every required joint 2 cm off; the extra joint is ignored
    Q[13] = 5.0
    err = joint_errors(_poses({3: Q}), _poses({3: P, 4: P}))
    assert list(err) == [3]
    np.testing.assert_allclose(err[3], 0.02)


def test_read_poses_json_names_the_file_and_the_problem(tmp_path):
    p = tmp_path / "poses.json"
    p.write_text(json.dumps({"format": "studiocap-poses/2"}))
    with pytest.raises(ValueError, match="poses.json.*studiocap-poses/1"):
        read_poses_json(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_poses_json(p)
    with pytest.raises(ValueError, match="no such poses file"):
        read_poses_json(tmp_path / "missing.json")


# -- both ways, percentiles, hidden cameras, the command -----------------------------------


def test_weighted_percentile_by_hand():
    from studiocap.evaluate import weighted_percentile

    assert weighted_percentile([3.0, 1.0, 2.0], [1.0, 1.0, 1.0], 50) == 2.0
    assert weighted_percentile([1.0, 2.0, 3.0], [0.0, 0.0, 1.0], 10) == 3.0
    assert weighted_percentile([1.0, 2.0], [1.0, 3.0], 25) == 1.0
    assert weighted_percentile([1.0, 2.0], [1.0, 3.0], 26) == 2.0
    assert np.isnan(weighted_percentile([], [], 50))
    with pytest.raises(ValueError, match="q must"):
        weighted_percentile([1.0], [1.0], 101)
    with pytest.raises(ValueError, match="same shape"):
        weighted_percentile([1.0], [1.0, 2.0], 5)


def test_surface_error_both_ways_on_spheres():
    inner = icosphere(4, 1.0)
    outer = icosphere(3, 1.02)  # coarser: the area weighting, not the vertex count, decides
    se = surface_error(inner.V, inner.F, outer.V, outer.F)
    assert se.both_mean == pytest.approx(0.02, abs=2e-3)
    assert se.both_p95 == pytest.approx(0.02, abs=3e-3) and se.both_p95 >= se.both_mean - 1e-3
    assert se.p95 >= se.mean - 1e-9 and se.recon_to_truth_p95 >= se.recon_to_truth - 1e-9


@pytest.fixture(scope="module")
def perfect(tmp_path_factory):
    """A template session and an 'output' that is its own truth."""
    import shutil

    from studiocap.simulate.session import simulate_session

    root = tmp_path_factory.mktemp("ev")
    simulate_session(root / "s", actor="template", n_frames=2, size=(96, 96), calibration_frames=0, init_frames=1, resolution=16)
    truth = root / "s" / "truth"
    out = root / "out"
    out.mkdir()
    shutil.copy(truth / "poses.json", out / "poses.json")
    shutil.copytree(truth / "meshes", out / "meshes_stc")
    return out, truth


def test_evaluate_output_of_the_truth_itself(perfect):
    from studiocap.evaluate import evaluate_output

    out, truth = perfect
    ev = evaluate_output(out, truth)
    assert ev.frames == [0, 1] and ev.joint_error_mean_m == 0.0
    assert ev.surface["stc"]["both_mean"] < 1e-6 and ev.surface["stc"]["both_p95"] < 1e-6
    sil = ev.silhouette["stc"]
    assert set(sil["input"]) == {f"c{i}" for i in range(8)} and set(sil["hidden"]) == {"h0"}
    assert sil["input_min"] > 0.99 and sil["hidden_min"] > 0.99  # the same ray casting
    assert "refined" not in ev.surface
    doc = ev.as_dict()
    assert doc["format"] == "studiocap-evaluation/1" and doc["report_iou_mean"] is None
    assert doc["warnings"] == []
    json.dumps(doc, allow_nan=False)


def test_evaluate_says_what_makes_its_figures_doubtful(perfect, tmp_path):
    import shutil

    from studiocap.evaluate import evaluate_output

    out0, truth = perfect
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    (out / "meshes_stc" / "000001.ply").unlink()  # one frame's mesh lost
    doc = json.loads((out / "poses.json").read_text())
    for fr in doc["frames"]:
        fr["positions"] = [[x + 1.0, y, z] for x, y, z in fr["positions"]]  # a metre off: another take's truth?
    (out / "poses.json").write_text(json.dumps(doc))
    ev = evaluate_output(out, truth, silhouettes=False, renders=False)
    assert len(ev.warnings) == 2
    assert "meshes_stc: no mesh file of frame(s) 1: its figures cover 1 of the 2 frames" in ev.warnings[0]
    assert ev.warnings[1].startswith("mean joint error 1000 mm")
    # a take imported from the footage's frames 2 on: its frame 0 is not the truth's frame 0
    take = tmp_path / "take"
    take.mkdir()
    (take / "take.toml").write_text('[take]\nformat = "studiocap-take/1"\nsource_frames = [2, 5]\n')
    ev = evaluate_output(out, truth, silhouettes=False, renders=False, take=take)
    assert any("imported from the footage's frames 2 on" in w and "not of the same instants" in w for w in ev.warnings)


def test_cli_evaluate_prints_and_writes_strict_json(perfect, tmp_path, capsys):
    from studiocap.cli import main

    out, truth = perfect
    js = tmp_path / "ev.json"
    assert main(["evaluate", str(out), "--truth", str(truth), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "IoU hidden" in text and "surface both ways" in text and "shoulder_l" in text
    doc = json.loads(js.read_text())
    assert doc["silhouette"]["stc"]["hidden"]["h0"] > 0.99
    assert main(["evaluate", str(tmp_path / "nothing"), "--truth", str(truth)]) == 2
    assert "no such reconstruction output folder" in capsys.readouterr().err


def test_surface_error_picture_of_spheres():
    from studiocap.evaluate import surface_error_picture

    s = icosphere(3, 0.5)
    V = s.V + [0.0, 0.0, 1.0]
    d = np.where(V[:, 0] > 0, 0.03, 0.0)
    img = surface_error_picture(V, s.F, d, max_mm=20.0, size=64)
    assert img.shape == (64 + 40, 4 * 48, 3) and img.dtype == np.uint8
    with pytest.raises(ValueError, match="distance_m"):
        surface_error_picture(V, s.F, d[:-1])


def test_cli_evaluate_writes_the_surface_error_picture(perfect, tmp_path, capsys):
    import cv2

    from studiocap.cli import main

    out, truth = perfect
    pic = tmp_path / "err.png"
    assert main(["evaluate", str(out), "--truth", str(truth), "--no-silhouettes", "--no-renders",
                 "--picture", str(pic)]) == 0
    assert "surface error picture (silhouette fit, frame 1)" in capsys.readouterr().out
    img = cv2.imread(str(pic))
    assert img is not None and img.shape[0] == 360
