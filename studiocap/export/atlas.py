"""Per-frame texture atlas of a reconstruction: UV layout, baked colours, textured OBJ and glTF.

Free-viewpoint video (the paper's reference [3], issue 16) renders view-dependently
(:mod:`toolkit.freeview`); a tool that takes a textured mesh instead (a DCC package, a
web viewer) needs one colour per surface point. For each frame this module

1. lays the mesh out in a texture atlas with xatlas (charts cut along high-curvature
   seams, packed into one ``w x h`` image with a gutter of ``padding`` texels;
   vertices on a seam are duplicated, ``vmapping`` gives each atlas vertex's mesh vertex);
2. bakes the colours: every texel whose centre lies in a chart triangle is the surface
   point at its barycentric coordinates, textured from the input cameras as if seen
   along its normal (:meth:`toolkit.freeview.ViewTexturer.surface_colors`: visibility
   by the depth test, Unstructured-Lumigraph weights, rim ramps); texels no camera sees
   and the gutter are filled from their neighbours (``cv2.inpaint``), so bilinear lookups
   at chart borders do not pick up the empty background;
3. writes ``<frame>.obj`` + ``.mtl`` + ``.png`` (Wavefront, ``vt`` with v up) and
   ``<frame>.glb`` (glTF 2.0 binary, +Y up as the other exporters, one mesh with
   ``TEXCOORD_0``, the PNG embedded as the base colour of an unlit-looking
   metallic-roughness material).

Colours are in the rig's reference colour space (the input images through their
cameras' ``color_transform``), like the renders before :func:`toolkit.freeview.to_camera_colors`.
File layout: docs/FORMATS.md, "Texture atlases".
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_int, check_mesh
from toolkit.fileio import atomic_write
from toolkit.mesh import face_normals

from .gltf import _ARRAY, _ELEMENTS, _FLOAT, _UINT, GlbBuffer
from .performance import Z_UP_TO_Y_UP

__all__ = ["TextureAtlas", "layout_atlas", "bake_atlas", "write_atlas_obj", "atlas_glb_bytes", "write_atlas_glb",
           "write_frame_atlases"]


class TextureAtlas(NamedTuple):
    """A mesh laid out in a texture atlas, with its baked image.

    Attributes
    ----------
    V : (p, 3) float64
        Atlas vertices [m] (mesh vertices, those on a chart seam repeated).
    F : (m, 3) int64
        Triangles into ``V``, the mesh's triangles in order and winding.
    uv : (p, 2) float64
        Texture coordinates in [0, 1]: ``u`` to the right, ``v`` down the image (glTF's
        convention; the OBJ writer flips ``v``).
    vmapping : (p,) int64
        The mesh vertex of each atlas vertex.
    image : (h, w, 3) uint8
        The baked colours (RGB); all black before :func:`bake_atlas`.
    coverage : (h, w) bool
        Texels inside a chart triangle and seen by some input camera.
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray
    vmapping: np.ndarray
    image: np.ndarray
    coverage: np.ndarray


def _xatlas() -> Any:
    try:
        import xatlas
    except ImportError as exc:  # pragma: no cover - xatlas is in the export extra
        raise ImportError("texture atlases need xatlas: pip install -e '.[export]' (or pip install xatlas)") from exc
    return xatlas


def layout_atlas(V: Any, F: Any, *, size: int = 1024, padding: int = 2) -> TextureAtlas:
    """UV layout of a mesh by xatlas, packed into about ``size x size`` texels.

    Parameters
    ----------
    V : (n, 3) float
        Vertices [m].
    F : (m, 3) int
        Triangles.
    size : int, default 1024
        The atlas resolution asked of xatlas [texels], 64 to 8192; the image it packs
        into may be a little smaller or larger (its width and height are the image's).
    padding : int, default 2
        Gutter between charts [texels], >= 0.

    Returns
    -------
    TextureAtlas
        With a black image and no coverage yet.
    """
    V, F = check_mesh(V, F)
    res = check_int(size, name="size", minimum=64, maximum=8192)
    pad = check_int(padding, name="padding", minimum=0, maximum=64)
    xa = _xatlas()
    atlas = xa.Atlas()
    atlas.add_mesh(np.ascontiguousarray(V, dtype=np.float32), np.ascontiguousarray(F, dtype=np.uint32))
    po = xa.PackOptions()
    po.resolution = res
    po.padding = pad
    atlas.generate(pack_options=po)
    vm, idx, uv = atlas[0]
    w, h = int(atlas.width), int(atlas.height)
    vm = np.asarray(vm, dtype=np.int64)
    return TextureAtlas(V[vm], np.asarray(idx, dtype=np.int64), np.asarray(uv, dtype=np.float64), vm,
                        np.zeros((h, w, 3), np.uint8), np.zeros((h, w), bool))


def bake_atlas(atlas: TextureAtlas, texturer: Any, *, fill_px: int = 3) -> TextureAtlas:
    """Bake the colours of every texel of ``atlas`` from a frame's input cameras.

    Parameters
    ----------
    atlas : TextureAtlas
        From :func:`layout_atlas` of the same mesh as ``texturer``'s.
    texturer : toolkit.freeview.ViewTexturer
        The frame's texturer (its mesh, input cameras, images and silhouettes).
    fill_px : int, default 3
        Radius of the inpainting that fills unseen texels and the gutter [texels].

    Returns
    -------
    TextureAtlas
        A new atlas with ``image`` and ``coverage``.
    """
    from toolkit.freeview import ViewTexturer

    if not isinstance(texturer, ViewTexturer):
        raise TypeError(f"texturer must be a ViewTexturer, got {type(texturer).__name__}")
    r = check_int(fill_px, name="fill_px", minimum=1, maximum=64)
    h, w = atlas.image.shape[:2]
    # triangle of every texel centre: triangles drawn with their ids (1-based; 0 = none),
    # at 1/16 texel precision; texel (x, y) has its centre at uv * size - 0.5
    ids = np.zeros((h, w), np.int32)
    P = atlas.uv * np.array([w, h]) - 0.5
    fixed = np.rint(P * 16).astype(np.int32)
    for j, tri in enumerate(atlas.F):
        cv2.fillConvexPoly(ids, fixed[tri], j + 1, lineType=cv2.LINE_8, shift=4)
    ty, tx = np.nonzero(ids)
    fid = ids[ty, tx].astype(np.int64) - 1
    a, b, c = (P[atlas.F[fid, k]] for k in range(3))
    q = np.stack([tx, ty], axis=1).astype(np.float64)
    v0, v1, v2 = b - a, c - a, q - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    den = np.where(np.abs(den) > 1e-12, den, 1e-12)
    l1 = np.clip((v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den, 0.0, 1.0)
    l2 = np.clip((v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den, 0.0, 1.0)
    s = l1 + l2
    over = s > 1.0
    l1[over] /= s[over]
    l2[over] /= s[over]
    l0 = 1.0 - l1 - l2
    T = atlas.V[atlas.F[fid]]  # (k, 3, 3)
    X = l0[:, None] * T[:, 0] + l1[:, None] * T[:, 1] + l2[:, None] * T[:, 2]
    N = face_normals(atlas.V, atlas.F)[fid]
    col, seen = texturer.surface_colors(X, N)
    image = np.zeros((h, w, 3), np.uint8)
    image[ty[seen], tx[seen]] = np.clip(np.rint(col[seen]), 0, 255).astype(np.uint8)
    coverage = np.zeros((h, w), bool)
    coverage[ty[seen], tx[seen]] = True
    if coverage.any():
        # unseen texels and the gutter: inpainted from the seen ones (bilinear lookups
        # at a chart's border then read colours of the chart, not black)
        todo = ~coverage
        near = cv2.dilate(coverage.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
        hole = (todo & (near | (ids > 0))).astype(np.uint8)
        image = cv2.inpaint(image, hole, r, cv2.INPAINT_TELEA)
    return atlas._replace(image=image, coverage=coverage)


def _atlas_png(atlas: TextureAtlas) -> bytes:
    """The atlas image as PNG bytes (for the OBJ's ``.png`` and the ``.glb``)."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(atlas.image, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - cv2 encodes any uint8 image
        raise OSError("could not encode the atlas PNG")
    return png.tobytes()


def write_atlas_obj(atlas: TextureAtlas, path: str | os.PathLike) -> Path:
    """Write ``path`` (``.obj``) with its ``.mtl`` and ``.png`` beside it (same stem).

    The OBJ is in the reconstruction's frame (world, +Z up, metres), ``vt`` with ``v``
    up (``1 - uv[:, 1]``), faces ``f v/vt`` 1-based, counter-clockwise from outside.
    """
    p = Path(path)
    if p.suffix.lower() != ".obj":
        raise ValueError(f"{p}: an atlas OBJ must end in .obj")
    stem = p.stem
    atomic_write(p.with_suffix(".png"), _atlas_png(atlas))
    mtl = (f"# studiocap texture atlas\nnewmtl atlas\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
           f"map_Kd {stem}.png\n")
    atomic_write(p.with_suffix(".mtl"), mtl.encode())
    lines = [f"# studiocap texture atlas: {len(atlas.V)} vertices, {len(atlas.F)} triangles\n",
             f"mtllib {stem}.mtl\n", "usemtl atlas\n"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in atlas.V]
    lines += [f"vt {u:.6f} {1.0 - v:.6f}\n" for u, v in atlas.uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}\n" for a, b, c in (atlas.F + 1)]
    atomic_write(p, "".join(lines).encode())
    return p


def atlas_glb_bytes(atlas: TextureAtlas, *, name: str = "frame") -> bytes:
    """The ``.glb`` of a baked atlas as bytes (see :func:`write_atlas_glb`)."""
    import pygltflib as g

    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="studiocap render --atlas"))
    buf = GlbBuffer(gl)

    pos = (atlas.V @ Z_UP_TO_Y_UP.T).astype(np.float32)
    attrs = g.Attributes(POSITION=buf.accessor(pos, _FLOAT, "VEC3", target=_ARRAY, minmax=True),
                         TEXCOORD_0=buf.accessor(atlas.uv.astype(np.float32), _FLOAT, "VEC2", target=_ARRAY))
    ind = buf.accessor(atlas.F.reshape(-1).astype(np.uint32), _UINT, "SCALAR", target=_ELEMENTS)
    gl.images.append(g.Image(bufferView=buf.view(_atlas_png(atlas)), mimeType="image/png"))
    gl.samplers.append(g.Sampler(magFilter=9729, minFilter=9729, wrapS=33071, wrapT=33071))
    gl.textures.append(g.Texture(source=0, sampler=0))
    gl.materials.append(g.Material(name="atlas", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorTexture=g.TextureInfo(index=0), metallicFactor=0.0, roughnessFactor=1.0)))
    gl.meshes.append(g.Mesh(name=name, primitives=[g.Primitive(attributes=attrs, indices=ind, material=0)]))
    gl.nodes.append(g.Node(name=name, mesh=0))
    gl.scenes.append(g.Scene(nodes=[0]))
    gl.scene = 0
    return buf.finish()


def write_atlas_glb(atlas: TextureAtlas, path: str | os.PathLike, *, name: str = "frame") -> Path:
    """Write a baked atlas as a glTF 2.0 binary: one textured mesh, +Y up, metres
    (:data:`~.performance.Z_UP_TO_Y_UP` applied), the atlas PNG embedded."""
    p = Path(path)
    atomic_write(p, atlas_glb_bytes(atlas, name=name))
    return p


def write_frame_atlases(
    out_dir: str | os.PathLike,
    take: Any,
    dest: str | os.PathLike,
    *,
    frames: tuple[int | None, int | None] | None = None,
    mesh_dir: str = "meshes",
    rig: Any = None,
    size: int = 1024,
    progress: Any = None,
) -> list[Path]:
    """Bake a texture atlas of every frame of a reconstruction into
    ``dest/<frame>.{obj,mtl,png,glb}`` (``%06d``).

    Parameters
    ----------
    out_dir : path-like
        The reconstruction output folder (``mesh_dir/<frame>.ply``).
    take : ingest.take.Take or path-like
        The take it was reconstructed from.
    dest : path-like
        Created if missing.
    frames, mesh_dir, rig
        As :func:`studiocap.freeview.render_output`.
    size : int, default 1024
        The atlas resolution (:func:`layout_atlas`).
    progress : callable(str), optional
        Receives one line per frame.

    Returns
    -------
    list of Path
        The ``.glb`` files written.
    """
    from ingest.take import Take
    from toolkit.mesh import read_mesh

    from ..freeview import FrameRenderer, _input_rig, output_frames

    tk = take if isinstance(take, Take) else Take.open(take)
    in_rig = _input_rig(tk, rig)
    todo = output_frames(out_dir, mesh_dir=mesh_dir, frames=frames)
    d = Path(dest)
    d.mkdir(parents=True, exist_ok=True)
    state = FrameRenderer(tk, in_rig, [], out_dir=out_dir)
    written = []
    for j, f in enumerate(todo):
        mesh = read_mesh(Path(out_dir) / mesh_dir / f"{f:06d}.ply")
        atlas = bake_atlas(layout_atlas(mesh.V, mesh.F, size=size), state.texturer(mesh.V, mesh.F, f))
        write_atlas_obj(atlas, d / f"{f:06d}.obj")
        written.append(write_atlas_glb(atlas, d / f"{f:06d}.glb", name=f"frame{f:06d}"))
        if progress is not None:
            progress(f"texture atlas of frame {f} ({j + 1}/{len(todo)})")
    return written
