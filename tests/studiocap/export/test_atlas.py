"""Tests of studiocap.export.atlas: per-frame texture atlas (xatlas layout, baked colours, OBJ and glb)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("xatlas", reason="texture atlases need xatlas (the export extra: pip install -e '.[export]')")

from studiocap.export.atlas import atlas_glb_bytes, bake_atlas, layout_atlas, write_atlas_glb, write_atlas_obj  # noqa: E402
from toolkit.camera import look_at  # noqa: E402
from toolkit.freeview import ViewTexturer  # noqa: E402
from toolkit.image_quality import psnr  # noqa: E402
from toolkit.mesh import icosphere  # noqa: E402
from toolkit.render import raycasting_scene  # noqa: E402


def color_field(X):
    """A view-independent colour field on the surface (0..255)."""
    return 127.5 + 100 * np.stack([np.sin(12 * X[:, 0]), np.sin(10 * X[:, 1] + 1), np.cos(14 * X[:, 2])], 1)


def cast(V, F, cam):
    import open3d as o3d

    o, d = cam.rays(cam.pixel_grid())
    hit = raycasting_scene(V, F).cast_rays(o3d.core.Tensor(np.hstack([o, d]).astype(np.float32)))
    t = hit["t_hit"].numpy()
    return o, d, t, hit["primitive_ids"].numpy().astype(np.int64), hit["primitive_uvs"].numpy()


def exact_image(V, F, cam):
    o, d, t, _, _ = cast(V, F, cam)
    ok = np.isfinite(t)
    img = np.zeros((len(o), 3))
    img[ok] = color_field(o[ok] + d[ok] * t[ok, None])
    return img.reshape(cam.height, cam.width, 3), ok.reshape(cam.height, cam.width)


@pytest.fixture(scope="module")
def baked():
    V, F = icosphere(3, radius=0.3, centre=(0, 0, 1))
    cams = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1], size=(128, 128), focal_px=250)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False))]
    shots = [exact_image(V, F, c) for c in cams]
    tex = ViewTexturer(V, F, cams, [s[0] for s in shots], masks=[s[1] for s in shots])
    return V, F, bake_atlas(layout_atlas(V, F, size=256), tex)


def test_the_layout_keeps_the_mesh(baked):
    V, F, atlas = baked
    assert atlas.F.shape == F.shape
    np.testing.assert_array_equal(atlas.vmapping[atlas.F], F)  # same triangles, same winding
    np.testing.assert_allclose(atlas.V, V[atlas.vmapping])
    assert atlas.uv.min() >= 0.0 and atlas.uv.max() <= 1.0
    h, w = atlas.image.shape[:2]
    assert atlas.coverage.shape == (h, w) and 0.3 < atlas.coverage.mean() < 1.0


def test_the_baked_atlas_renders_the_surface_colors(baked):
    """A view no camera had, coloured by the atlas alone (texel lookup at each hit's
    texture coordinates), matches the true colour field."""
    import cv2

    V, F, atlas = baked
    view = look_at("v", [3 * np.cos(0.4), 3 * np.sin(0.4), 1.2], [0, 0, 1], size=(128, 128), focal_px=250)
    _, _, t, prim, bary = cast(V, F, view)
    ok = np.isfinite(t)
    tri = atlas.F[prim[ok]]
    b1, b2 = bary[ok, 0:1], bary[ok, 1:2]
    uv = (1 - b1 - b2) * atlas.uv[tri[:, 0]] + b1 * atlas.uv[tri[:, 1]] + b2 * atlas.uv[tri[:, 2]]
    h, w = atlas.image.shape[:2]
    m = (uv * [w, h] - 0.5).astype(np.float32).reshape(-1, 1, 2)
    col = cv2.remap(atlas.image.astype(np.float32), m[..., 0], m[..., 1], cv2.INTER_LINEAR).reshape(-1, 3)
    gt, gm = exact_image(V, F, view)
    assert np.array_equal(gm.ravel(), ok)
    assert psnr(col, gt.reshape(-1, 3)[ok]) > 40.0


def test_obj_files(baked, tmp_path):
    _, F, atlas = baked
    p = write_atlas_obj(atlas, tmp_path / "000000.obj")
    lines = p.read_text().splitlines()
    assert lines[1] == "mtllib 000000.mtl"
    assert sum(ln.startswith("v ") for ln in lines) == len(atlas.V)
    assert sum(ln.startswith("vt ") for ln in lines) == len(atlas.uv)
    faces = [ln for ln in lines if ln.startswith("f ")]
    assert len(faces) == len(F) and faces[0] == "f {0}/{0} {1}/{1} {2}/{2}".format(*(atlas.F[0] + 1))
    assert "map_Kd 000000.png" in (tmp_path / "000000.mtl").read_text()
    import cv2

    assert cv2.imread(str(tmp_path / "000000.png")).shape == atlas.image.shape
    with pytest.raises(ValueError, match=r"\.obj"):
        write_atlas_obj(atlas, tmp_path / "x.ply")


def test_glb_passes_the_validator(baked, gltf_validator, tmp_path):
    _, _, atlas = baked
    p = write_atlas_glb(atlas, tmp_path / "000000.glb")
    report = gltf_validator(p)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]


def test_glb_round_trip(baked):
    import pygltflib

    _, _, atlas = baked
    gl = pygltflib.GLTF2.load_from_bytes(atlas_glb_bytes(atlas))
    prim = gl.meshes[0].primitives[0]
    assert gl.accessors[prim.attributes.POSITION].count == len(atlas.V)
    assert gl.accessors[prim.attributes.TEXCOORD_0].count == len(atlas.uv)
    assert gl.accessors[prim.indices].count == atlas.F.size
    assert gl.images[0].mimeType == "image/png"


def test_bad_input(baked):
    V, F, atlas = baked
    with pytest.raises(ValueError, match="size"):
        layout_atlas(V, F, size=16)
    with pytest.raises(TypeError, match="texturer"):
        bake_atlas(atlas, object())
