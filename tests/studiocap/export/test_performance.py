"""Tests of studiocap.export.performance: reading a reconstruction output folder."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from studiocap.export import Z_UP_TO_Y_UP, read_performance
from toolkit.body import JOINT_NAMES

from .conftest import FRAMES


def test_shapes_and_frames(perf):
    n = perf.model.n_vertices
    assert perf.frames.tolist() == list(range(FRAMES))
    assert perf.vertices.shape == (FRAMES, n, 3) and perf.poses.shape == (FRAMES, 35)
    assert perf.joints.shape == (FRAMES, 17, 3) and perf.local_rotations.shape == (FRAMES, 17, 3, 3)
    assert perf.colors is None


def test_bind_pose_skin_reproduces_the_model_surface(perf):
    # One joint per vertex, rigid: V = P_j + Q_j (bind - bind_joint_j) is the model exactly.
    j = perf.vertex_joint
    for f in range(FRAMES):
        kinP = perf.joints[f]
        V = kinP[j] + np.einsum("nab,nb->na", perf.world_rotations[f, j], perf.bind_vertices - perf.bind_joints[j])
        np.testing.assert_allclose(V, perf.model_vertices[f], atol=1e-12)


def test_bind_offsets_carry_the_refinement(perf):
    R = perf.world_rotations[:, perf.vertex_joint]
    back = perf.model_vertices + np.einsum("knab,knb->kna", R, perf.bind_offsets)
    np.testing.assert_allclose(back, perf.vertices, atol=1e-12)
    assert 1e-4 < np.abs(perf.bind_offsets).max() < 0.01  # the sample's stand-in detail


def test_local_rotations_compose_to_world(perf):
    from toolkit.body import JOINT_PARENTS

    for j, p in enumerate(JOINT_PARENTS):
        if p >= 0:
            np.testing.assert_allclose(perf.world_rotations[:, p] @ perf.local_rotations[:, j], perf.world_rotations[:, j], atol=1e-12)
    # The bind offsets chain up to the bind joints.
    assert np.allclose(perf.offsets[JOINT_NAMES.index("spine")], perf.bind_joints[1] - perf.bind_joints[0])


def test_axis_conversion_is_a_proper_rotation():
    C = Z_UP_TO_Y_UP
    np.testing.assert_allclose(C @ C.T, np.eye(3))
    assert np.linalg.det(C) == pytest.approx(1.0)
    np.testing.assert_allclose(C @ [0, 0, 1], [0, 1, 0])  # studio up is +Y


def test_stc_surface_is_the_model_surface(recon):
    p = read_performance(recon, surface="meshes_stc")
    np.testing.assert_allclose(p.vertices, p.model_vertices, atol=1e-9)


@pytest.mark.parametrize("kw, match", [({"fps": 0.0}, "fps"), ({"surface": "other"}, "surface")])
def test_bad_options(recon, kw, match):
    with pytest.raises(ValueError, match=match):
        read_performance(recon, **kw)


def test_missing_folder_and_files(recon, tmp_path):
    with pytest.raises(ValueError, match="no such reconstruction output folder"):
        read_performance(tmp_path / "absent")
    broken = tmp_path / "out"
    shutil.copytree(recon, broken)
    (broken / "meshes" / "000002.ply").unlink()
    with pytest.raises(ValueError, match=r"000002\.ply: no mesh for frame 2"):
        read_performance(broken)
    (broken / "poses.json").write_text(json.dumps({"format": "studiocap-poses/1", "params": [], "joints": [], "frames": []}))
    with pytest.raises(ValueError, match="poses.json: params or joints differ"):
        read_performance(broken)


def test_mesh_of_another_model_is_refused(recon, tmp_path):
    from toolkit.mesh import icosphere, write_mesh

    broken = tmp_path / "out"
    shutil.copytree(recon, broken)
    s = icosphere(1)
    write_mesh(broken / "meshes" / "000000.ply", s.V, s.F)
    with pytest.raises(ValueError, match=r"000000\.ply: 42 vertices, the body model of body.json has"):
        read_performance(broken)


def test_read_ply_vertices_colors_and_errors(recon, recon_colored, tmp_path):
    from studiocap.export.performance import read_ply_vertices

    V, c = read_ply_vertices(recon / "meshes" / "000000.ply")
    assert V.shape[1] == 3 and c is None
    V2, c2 = read_ply_vertices(recon_colored / "meshes" / "000000.ply")
    np.testing.assert_allclose(V2, V)
    assert c2.shape == V.shape and 0 <= c2.min() and c2.max() <= 1
    with pytest.raises(ValueError, match="no such mesh file"):
        read_ply_vertices(tmp_path / "absent.ply")
    (tmp_path / "x.ply").write_text("not a ply")
    with pytest.raises(ValueError, match=r"x\.ply: not a readable PLY mesh file"):
        read_ply_vertices(tmp_path / "x.ply")


def test_consecutive_index(perf):
    import dataclasses

    assert perf.consecutive_index.tolist() == list(range(FRAMES))
    sub = dataclasses.replace(perf, frames=np.array([3, 4, 7]))
    assert sub.consecutive_index.tolist() == [0, 1, 1, 1, 2]
