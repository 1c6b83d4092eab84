"""Read a rigged, skinned triangle mesh from a glTF 2.0 binary (``.glb``) file.

The independent actor of the simulated studio (:mod:`.base_mesh`) is a third party's
rigged mesh: one skinned mesh, a skeleton of nodes, inverse bind matrices and four
joint influences per vertex (``JOINTS_0`` / ``WEIGHTS_0``). :func:`read_skinned_glb`
returns it in studiocap's world convention, ready for linear blend skinning:

- glTF is +Y up; studiocap's world is +Z up: ``(x, y, z)_gltf -> (x, -z, y)`` (a
  rotation of +90 degrees about X), applied to the vertices and the bone frames;
- the rest surface is the skinned bind pose, ``v = sum_j w_j G_j IBM_j v_mesh`` with
  ``G_j`` the joint's global node transform of the scene (for a skinned mesh the
  mesh node's own transform is ignored, as the glTF specification says);
- vertices split only for texture seams (same position) are welded into one, so the
  surface is a closed manifold where the file's is.

Parsing uses pygltflib; facing direction and scale are left as the file has them.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["SkinnedMesh", "read_skinned_glb"]

#: glTF (+Y up) to studiocap world (+Z up).
GLTF_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class SkinnedMesh(NamedTuple):
    """A skinned triangle mesh in its rest (bind) pose, studiocap world frame.

    Attributes
    ----------
    V : (n, 3) float64
        Rest vertex positions [m].
    F : (m, 3) int64
        Triangles, counter-clockwise seen from outside.
    weights : (n, b) float64
        Skin weight of every vertex on every bone (rows sum to 1).
    bone_names : tuple of str
        The ``b`` bones (the skin's joints, in the skin's order).
    bone_parents : (b,) int64
        Index of each bone's parent bone, -1 for a bone whose parent is not a bone.
    bone_rest : (b, 4, 4) float64
        Global rest transform of each bone (rotation columns: the bone's local axes in
        the world; translation: the bone's head, its pivot) [m].
    """

    V: np.ndarray
    F: np.ndarray
    weights: np.ndarray
    bone_names: tuple[str, ...]
    bone_parents: np.ndarray
    bone_rest: np.ndarray


def _local_matrix(node) -> np.ndarray:
    if node.matrix:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # glTF: column-major
    M = np.eye(4)
    R = Rotation.from_quat(node.rotation).as_matrix() if node.rotation else np.eye(3)  # quaternions x y z w
    S = np.diag(node.scale) if node.scale else np.eye(3)
    M[:3, :3] = R @ S
    if node.translation:
        M[:3, 3] = node.translation
    return M


def read_skinned_glb(path: str | os.PathLike) -> SkinnedMesh:
    """Read the first skinned mesh of a ``.glb`` file (see the module docstring).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    SkinnedMesh

    Raises
    ------
    OSError
        The file is missing.
    ValueError
        Naming the file: not a glTF binary, or without a skinned triangle mesh.
    """
    try:
        import pygltflib
    except ImportError as exc:  # pragma: no cover - a core dependency
        raise ImportError("reading .glb actors needs pygltflib: pip install pygltflib") from exc
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise OSError(f"{p}: no such file")
    try:
        g = pygltflib.GLTF2().load_binary(p)
        blob = g.binary_blob()
    except Exception as exc:  # pygltflib raises assorted errors on a bad file
        raise ValueError(f"{p}: not a readable glTF binary ({type(exc).__name__}: {exc})") from None
    if blob is None:
        raise ValueError(f"{p}: glTF binary without a binary buffer")

    def accessor(i: int) -> np.ndarray:
        a = g.accessors[i]
        bv = g.bufferViews[a.bufferView]
        dt = np.dtype(_DTYPES[a.componentType])
        k = _WIDTH[a.type]
        off = (bv.byteOffset or 0) + (a.byteOffset or 0)
        item = dt.itemsize * k
        stride = bv.byteStride or item
        raw = np.frombuffer(blob, np.uint8, count=stride * (a.count - 1) + item, offset=off)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(a.count, item), strides=(stride, 1))
        return np.ascontiguousarray(rows).view(dt).reshape(a.count, k)

    prims = [(n, pr) for n in g.nodes if n.mesh is not None and n.skin is not None
             for pr in g.meshes[n.mesh].primitives]
    prims = [(n, pr) for n, pr in prims if (pr.mode in (None, 4)) and pr.attributes.JOINTS_0 is not None
             and pr.attributes.WEIGHTS_0 is not None and pr.indices is not None]
    if not prims:
        raise ValueError(f"{p}: no skinned triangle mesh (JOINTS_0, WEIGHTS_0 and indices) in the file")
    node, prim = prims[0]
    skin = g.skins[node.skin]
    V = accessor(prim.attributes.POSITION).astype(np.float64)
    F = accessor(prim.indices).reshape(-1, 3).astype(np.int64)
    J = accessor(prim.attributes.JOINTS_0).astype(np.int64)
    Wt = accessor(prim.attributes.WEIGHTS_0).astype(np.float64)
    if np.issubdtype(_DTYPES[g.accessors[prim.attributes.WEIGHTS_0].componentType], np.integer):
        Wt /= np.iinfo(_DTYPES[g.accessors[prim.attributes.WEIGHTS_0].componentType]).max
    nb = len(skin.joints)
    if skin.inverseBindMatrices is not None:
        IBM = accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
    else:
        IBM = np.repeat(np.eye(4)[None], nb, axis=0)

    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
    cache: dict[int, np.ndarray] = {}

    def global_matrix(i: int) -> np.ndarray:
        if i not in cache:
            up = global_matrix(parent[i]) if i in parent else np.eye(4)
            cache[i] = up @ _local_matrix(g.nodes[i])
        return cache[i]

    G = np.stack([global_matrix(j) for j in skin.joints])
    W = np.zeros((len(V), nb))
    np.add.at(W, (np.repeat(np.arange(len(V)), J.shape[1]), J.ravel()), Wt.ravel())
    W /= np.maximum(W.sum(axis=1, keepdims=True), 1e-12)
    # bind pose -> rest pose of the scene: sum_j w_j G_j IBM_j v
    M = G @ IBM
    Vh = np.hstack([V, np.ones((len(V), 1))])
    rest = np.einsum("nb,bij,nj->ni", W, M[:, :3, :], Vh)
    # weld vertices split only for texture seams
    _, first, inverse = np.unique(rest.round(7), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    remap = np.empty(len(order), np.int64)
    remap[order] = np.arange(len(order))
    keep = first[order]
    F = remap[inverse.ravel()][F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    rest, W = rest[keep], W[keep]

    B = np.eye(4)
    B[:3, :3] = GLTF_TO_WORLD
    bone_rest = B @ G
    # bone frames without the scene's scale: unit axes
    bone_rest[:, :3, :3] /= np.linalg.norm(bone_rest[:, :3, :3], axis=1, keepdims=True)
    index = {j: k for k, j in enumerate(skin.joints)}
    parents = np.array([index.get(parent.get(j, -1), -1) for j in skin.joints], dtype=np.int64)
    names = tuple(g.nodes[j].name or f"bone_{k}" for k, j in enumerate(skin.joints))
    return SkinnedMesh(V=rest @ GLTF_TO_WORLD.T, F=F, weights=W, bone_names=names, bone_parents=parents,
                       bone_rest=bone_rest)
