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
