"""Tests of studiocap.export.gltf: the .glb export, its validation and round trip."""

from __future__ import annotations

import numpy as np
import pytest

from studiocap.export import read_performance
from studiocap.export.gltf import glb_bytes, read_glb, write_glb

from .conftest import FRAMES


@pytest.fixture(scope="module")
def glb(perf, tmp_path_factory):
    p = tmp_path_factory.mktemp("glb") / "p.glb"
    write_glb(perf, p)
    return p


def test_round_trip_vertices_and_joints(perf, glb):
    back = read_glb(glb)
    assert back.times == pytest.approx(np.arange(FRAMES) / 25.0)
    np.testing.assert_array_equal(back.faces, perf.faces)
    assert np.abs(back.bind_vertices - perf.bind_vertices).max() < 1e-6
    assert np.abs(back.vertices - perf.vertices).max() < 1e-6  # skin + morph target = refined surface
    assert np.abs(back.joints - perf.joints).max() < 1e-3 * 1e-3  # well below the 1 mm asked


def test_validator_finds_no_errors_or_warnings(glb, gltf_validator):
    issues = gltf_validator(glb)
    assert issues["numErrors"] == 0, issues["messages"]
    assert issues["numWarnings"] == 0, issues["messages"]


def test_validator_catches_a_broken_file(glb, gltf_validator, tmp_path):
    # A check that cannot fail is no check: a skin whose weights no longer sum to one.
    data = bytearray(glb.read_bytes())
    bad = tmp_path / "bad.glb"
    import pygltflib

    gl = pygltflib.GLTF2.load_from_bytes(bytes(data))
    acc = gl.accessors[gl.meshes[0].primitives[0].attributes.WEIGHTS_0]
    bv = gl.bufferViews[acc.bufferView]
    blob = bytearray(gl.binary_blob())
    w = np.frombuffer(blob, dtype=np.float32, count=4 * acc.count, offset=bv.byteOffset).copy()
    w[0] = 0.5
    blob[bv.byteOffset : bv.byteOffset + w.nbytes] = w.tobytes()
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(bad))
    assert gltf_validator(bad)["numErrors"] >= 1


def test_loads_through_pygltflib_with_a_skin_and_one_target_per_frame(perf, glb):
    import pygltflib

    gl = pygltflib.GLTF2().load_binary(str(glb))
    assert [n.name for n in gl.nodes[1:]] == list(perf.model.joint_names)
    assert len(gl.skins[0].joints) == 17
    prim = gl.meshes[0].primitives[0]
    assert len(prim.targets) == FRAMES
    assert gl.meshes[0].extras["targetNames"][0] == "frame_000000"
    assert gl.accessors[prim.attributes.POSITION].count == perf.model.n_vertices


def test_y_up(perf, glb):
    import pygltflib

    gl = pygltflib.GLTF2().load_binary(str(glb))
    acc = gl.accessors[gl.meshes[0].primitives[0].attributes.POSITION]
    height = acc.max[1] - acc.min[1]
    assert height == pytest.approx(np.ptp(perf.bind_vertices[:, 2]), abs=1e-5)  # glTF +Y is studio +Z
    assert acc.min[1] == pytest.approx(0.0, abs=1e-5)  # bind pose on the floor


def test_no_refinement_writes_no_targets(recon, glb):
    perf = read_performance(recon, surface="meshes_stc")
    import pygltflib

    gl = pygltflib.GLTF2.load_from_bytes(glb_bytes(perf))
    assert not gl.meshes[0].primitives[0].targets
    assert len(glb_bytes(perf)) < 0.5 * len(glb_bytes(read_performance(recon)))
    back_path = recon.parent / "stc.glb"
    write_glb(perf, back_path)
    assert np.abs(read_glb(back_path).vertices - perf.vertices).max() < 1e-6


def test_vertex_colors(recon_colored, gltf_validator, tmp_path):
    perf = read_performance(recon_colored)
    assert perf.colors is not None
    p = tmp_path / "c.glb"
    write_glb(perf, p)
    back = read_glb(p)
    assert back.colors is not None and np.abs(back.colors - perf.colors[0]).max() < 1e-6
    assert gltf_validator(p)["numErrors"] == 0


def test_bad_input(tmp_path):
    with pytest.raises(TypeError, match="perf must be a Performance"):
        glb_bytes("not a performance")
    p = tmp_path / "x.glb"
    p.write_bytes(b"not a glb at all")
    with pytest.raises(ValueError, match=r"x\.glb: not a readable \.glb"):
        read_glb(p)
