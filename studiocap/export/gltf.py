"""glTF 2.0 binary (``.glb``) export of a performance: skinned body, skeleton animation, refined surface.

What the file holds (all in glTF's +Y-up frame, :data:`~.performance.Z_UP_TO_Y_UP`
applied to every position and rotation; metres):

* one mesh, the fitted body of Sect. 5 in the bind pose (the rest pose on the floor at
  the origin), skinned to a skin of the 17 joints; every vertex has weight 1 on the
  joint of its segment (the body model's segments are rigid, so this skin reproduces
  the model surface exactly);
* the joints as a node hierarchy (``JOINT_NAMES``), each node's translation its fitted
  bind offset from the parent (bone lengths with the fitted bone scales);
* one animation, ``performance``: the root's translation and every joint's rotation
  relative to its parent per frame (LINEAR), and the morph-target weights (STEP);
* the refined surface of ``meshes/`` (Sect. 7) as **morph targets**, one per frame, each
  the frame's offset from the skinned model surface carried into the bind pose; the
  animation switches exactly one target on per frame. Morph targets rather than a
  sequence of meshes, because the body stays one skinned object that the skeleton
  drives (Blender imports it as one armature-deformed mesh with a shape key per frame,
  three.js plays it with its animation mixer) and the file is smaller (no per-frame
  indices or skin data). A target costs 12 bytes per vertex and frame (24 frames of
  the default 3,688-vertex body: 1.25 MB in all; 1,000 frames of the 15,524-vertex
  body would be ~190 MB, where a tool's per-frame cache, USD or Alembic, fits better).
  Where ``meshes/`` equals the model surface (``--no-refine``) no targets are written;
* ``COLOR_0`` where the meshes' PLY files carry vertex colours (those of the first frame).

:func:`read_glb` reads such a file back (through pygltflib) and poses it, for the round
trip tests.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import JOINT_NAMES, JOINT_PARENTS

from .performance import Z_UP_TO_Y_UP, Performance

__all__ = ["write_glb", "glb_bytes", "read_glb", "GlbPerformance", "GlbBuffer"]

_C = Z_UP_TO_Y_UP
_FLOAT, _USHORT, _UINT, _UBYTE = 5126, 5123, 5125, 5121
_ARRAY, _ELEMENTS = 34962, 34963
# Morph offsets below this [m] everywhere count as "no refinement": no targets written.
_NO_DETAIL_M = 1e-9


class GlbBuffer:
    """The one binary buffer of a ``.glb`` being built: buffer views and accessors appended
    to a :class:`pygltflib.GLTF2`, 4-byte aligned as glTF requires; :meth:`finish` writes
    the buffer and returns the file's bytes. Shared by every ``.glb`` writer of the
    package (:func:`glb_bytes`, :func:`~.atlas.atlas_glb_bytes`)."""

    def __init__(self, gltf: object) -> None:
        self.gltf: Any = gltf
        self.blob = bytearray()

    def view(self, data: bytes, *, target: int | None = None) -> int:
        """Append ``data`` as a buffer view; returns its index."""
        import pygltflib as g

        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data),
                                                  target=target))
        self.blob.extend(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, arr: np.ndarray, ctype: int, atype: str, *, target: int | None = None,
                 minmax: bool = False) -> int:
        """Append the rows of ``arr`` as an accessor of component type ``ctype`` and type
        ``atype`` ('SCALAR', 'VEC3', ...), with their bounds where ``minmax``; returns its index."""
        import pygltflib as g

        data = np.ascontiguousarray(arr)
        acc = g.Accessor(bufferView=self.view(data.tobytes(), target=target), componentType=ctype,
                         count=len(data), type=atype)
        if minmax:
            rows = data.reshape(len(data), -1)
            acc.min = rows.min(axis=0).astype(float).tolist()
            acc.max = rows.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def finish(self) -> bytes:
        """Write the buffer into the glTF and return the ``.glb`` bytes."""
        import pygltflib as g

        while len(self.blob) % 4:
            self.blob.append(0)
        self.gltf.buffers.append(g.Buffer(byteLength=len(self.blob)))
        self.gltf.set_binary_blob(bytes(self.blob))
        return b"".join(self.gltf.save_to_bytes())


def _continuous_quaternions(q: np.ndarray) -> np.ndarray:
    # q and -q are the same rotation; keep neighbours on one hemisphere so that the
    # LINEAR (slerp) interpolation between frames takes the short way.
    q = q.copy()
    for i in range(1, len(q)):
        flip = np.sum(q[i] * q[i - 1], axis=-1) < 0
        q[i, flip] *= -1
    return q


def glb_bytes(perf: Performance, *, name: str = "performance") -> bytes:
    """The ``.glb`` of a performance as bytes (see :func:`write_glb`)."""
    import pygltflib as g

    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    k, n = perf.vertices.shape[:2]
    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="studiocap export"))
    buf = GlbBuffer(gl)
    add = buf.accessor

    pos = (perf.bind_vertices @ _C.T).astype(np.float32)
    attrs = g.Attributes(POSITION=add(pos, _FLOAT, "VEC3", target=_ARRAY, minmax=True))
    if perf.colors is not None:
        attrs.COLOR_0 = add(perf.colors[0].astype(np.float32), _FLOAT, "VEC3", target=_ARRAY)
    joints4 = np.zeros((n, 4), dtype=np.uint8)
    joints4[:, 0] = perf.vertex_joint
    weights4 = np.zeros((n, 4), dtype=np.float32)
    weights4[:, 0] = 1.0
    attrs.JOINTS_0 = add(joints4, _UBYTE, "VEC4", target=_ARRAY)
    attrs.WEIGHTS_0 = add(weights4, _FLOAT, "VEC4", target=_ARRAY)
    F = perf.faces
    idx = add(F.reshape(-1).astype(np.uint16 if n < 65535 else np.uint32), _USHORT if n < 65535 else _UINT, "SCALAR",
              target=_ELEMENTS)
    offsets = perf.bind_offsets @ _C.T
    morph = bool(np.abs(offsets).max() > _NO_DETAIL_M)
    targets = [{"POSITION": add(offsets[f].astype(np.float32), _FLOAT, "VEC3", target=_ARRAY, minmax=True)} for f in range(k)] if morph else []
    gl.materials.append(g.Material(name="body", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorFactor=[0.8, 0.78, 0.74, 1.0], metallicFactor=0.0, roughnessFactor=0.8)))
    prim = g.Primitive(attributes=attrs, indices=idx, material=0, mode=4)
    if targets:
        prim.targets = [g.Attributes(POSITION=t["POSITION"]) for t in targets]
    mesh = g.Mesh(name="body", primitives=[prim])
    if targets:
        mesh.weights = [0.0] * k
        mesh.extras = {"targetNames": [f"frame_{f:06d}" for f in perf.frames]}
    gl.meshes.append(mesh)

    # Nodes: 0 = the skinned mesh (a scene root, no transform, as glTF asks), 1.. = joints.
    offs = perf.offsets @ _C.T
    gl.nodes.append(g.Node(name="body", mesh=0, skin=0))
    children: dict[int, list[int]] = {j: [] for j in range(len(JOINT_NAMES))}
    for j, p in enumerate(JOINT_PARENTS):
        if p >= 0:
            children[p].append(j + 1)
    for j, jn in enumerate(JOINT_NAMES):
        gl.nodes.append(g.Node(name=jn, translation=offs[j].tolist(), children=children[j] or []))
    ibm = np.repeat(np.eye(4, dtype=np.float32)[None], len(JOINT_NAMES), axis=0)
    ibm[:, :3, 3] = -(perf.bind_joints @ _C.T)
    # glTF matrices are column-major: the transpose of numpy's row-major layout.
    ibm_acc = add(ibm.transpose(0, 2, 1).copy(), _FLOAT, "MAT4")
    gl.skins.append(g.Skin(name="skeleton", joints=list(range(1, len(JOINT_NAMES) + 1)), skeleton=1,
                           inverseBindMatrices=ibm_acc))
    gl.scenes.append(g.Scene(name=name, nodes=[0, 1]))
    gl.scene = 0

    times = (perf.frames / perf.fps).astype(np.float32)  # the take's clock, as USD's time codes and Alembic's samples
    t_acc = add(times, _FLOAT, "SCALAR", minmax=True)
    samplers: list = []
    channels: list = []
    root_t = (perf.poses[:, :3] @ _C.T).astype(np.float32)
    samplers.append(g.AnimationSampler(input=t_acc, output=add(root_t, _FLOAT, "VEC3"), interpolation="LINEAR"))
    channels.append(g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=1, path="translation")))
    Rl = _C @ perf.local_rotations @ _C.T
    quats = _continuous_quaternions(Rotation.from_matrix(Rl.reshape(-1, 3, 3)).as_quat().reshape(k, -1, 4))
    for j in range(len(JOINT_NAMES)):
        samplers.append(g.AnimationSampler(input=t_acc, output=add(quats[:, j].astype(np.float32), _FLOAT, "VEC4"),
                                           interpolation="LINEAR"))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                           target=g.AnimationChannelTarget(node=j + 1, path="rotation")))
    if targets:
        w = np.eye(k, dtype=np.float32).reshape(-1)
        samplers.append(g.AnimationSampler(input=t_acc, output=add(w, _FLOAT, "SCALAR"), interpolation="STEP"))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1, target=g.AnimationChannelTarget(node=0, path="weights")))
    gl.animations.append(g.Animation(name=name, samplers=samplers, channels=channels))
    return buf.finish()


def write_glb(perf: Performance, path: str | os.PathLike, *, name: str = "performance") -> None:
    """Write a performance as a glTF 2.0 binary file (see the module docstring).

    Parameters
    ----------
    perf : Performance
    path : path
        Target ``.glb`` file.
    name : str, default 'performance'
        Name of the scene and of the animation.
    """
    data = glb_bytes(perf, name=name)
    p = os.fspath(path)
    tmp = f"{p}.tmp{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, p)


class GlbPerformance(NamedTuple):
    """A ``.glb`` written by :func:`write_glb`, read back and posed (studio frame, +Z up).

    Attributes
    ----------
    bind_vertices : (n, 3) float64
        The mesh's POSITION [m].
    faces : (m, 3) int64
    colors : (n, 3) float64 or None
    times : (k,) float64
        Key times of the animation [s].
    joints : (k, 17, 3) float64
        World joint positions at each key time [m].
    vertices : (k, n, 3) float64
        The skinned surface with the frame's morph target at each key time [m].
    """

    bind_vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None
    times: np.ndarray
    joints: np.ndarray
    vertices: np.ndarray


def read_glb(path: str | os.PathLike) -> GlbPerformance:
    """Read a ``.glb`` of :func:`write_glb` and evaluate its skin at every key time.

    The evaluation follows the glTF 2.0 skinning equation
    ``v' = sum_i w_i * G(joint_i) @ IBM_i @ v`` with node transforms ``T @ R @ S``.
    """
    import pygltflib as g

    p = os.fspath(path)
    try:
        gl = g.GLTF2().load_binary(p)
    except Exception as exc:  # pygltflib raises bare Exceptions on bad files
        raise ValueError(f"{p}: not a readable .glb ({exc})") from None
    blob = gl.binary_blob()
    dt = {_FLOAT: np.float32, _USHORT: np.uint16, _UINT: np.uint32, _UBYTE: np.uint8}
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}

    def get(i: int) -> np.ndarray:
        a = gl.accessors[i]
        bv = gl.bufferViews[a.bufferView]
        arr = np.frombuffer(blob, dtype=dt[a.componentType], count=a.count * width[a.type],
                            offset=bv.byteOffset + (a.byteOffset or 0))
        return arr.reshape(a.count, -1).astype(np.float64)

    prim = gl.meshes[0].primitives[0]
    V = get(prim.attributes.POSITION)
    Fc = get(prim.indices).astype(np.int64).reshape(-1, 3)
    cols = get(prim.attributes.COLOR_0) if prim.attributes.COLOR_0 is not None else None
    J = get(prim.attributes.JOINTS_0).astype(np.int64)[:, 0]
    skin = gl.skins[0]
    ibm = get(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    nodes = gl.nodes
    anim = gl.animations[0]
    times = None
    trs: dict[tuple[int, str], np.ndarray] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        times = get(s.input)[:, 0]
        trs[(ch.target.node, ch.target.path)] = get(s.output)
    if times is None:
        raise ValueError(f"{p}: the animation has no channels")
    k = len(times)
    parent = {c: i for i, nd in enumerate(nodes) for c in (nd.children or [])}
    G: dict[int, np.ndarray] = {}

    def local(i: int, f: int) -> np.ndarray:
        nd = nodes[i]
        M = np.eye(4)
        t = trs.get((i, "translation"))
        M[:3, 3] = t[f] if t is not None else (nd.translation or [0, 0, 0])
        q = trs.get((i, "rotation"))
        qq = q[f] if q is not None else (nd.rotation or [0, 0, 0, 1])
        M[:3, :3] = Rotation.from_quat(qq).as_matrix()
        return M

    Ci = np.eye(4)
    Ci[:3, :3] = _C.T
    joints = np.empty((k, len(skin.joints), 3))
    verts = np.empty((k, len(V), 3))
    wkey = (0, "weights")
    targets = [get(t["POSITION"] if isinstance(t, dict) else t.POSITION) for t in (prim.targets or [])]
    for f in range(k):
        G.clear()

        def glob(i: int) -> np.ndarray:
            if i not in G:
                G[i] = (glob(parent[i]) if i in parent else np.eye(4)) @ local(i, f)
            return G[i]

        M = np.stack([Ci @ glob(jn) @ ibm[a] for a, jn in enumerate(skin.joints)])
        joints[f] = np.stack([(Ci @ glob(jn))[:3, 3] for jn in skin.joints])
        Vm = V.copy()
        if targets and wkey in trs:
            w = trs[wkey].reshape(k, -1)[f]
            for t, wt in zip(targets, w):
                if wt:
                    Vm += wt * t
        verts[f] = np.einsum("nab,nb->na", M[J, :3, :3], Vm) + M[J, :3, 3]
    return GlbPerformance(bind_vertices=V @ _C, faces=Fc, colors=cols, times=times, joints=joints, vertices=verts)
