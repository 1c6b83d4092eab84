"""The independent actor: a third party's rigged, skinned body mesh (``base-mesh``).

A simulated actor made from the body model's own template can always be fitted
exactly; this one is not (issue 13). It is the CC0 male base mesh of
``../shared/data/actors/male_base_mesh.glb`` (its own topology, skeleton and skin
weights, read by :func:`.gltf_skin.read_skinned_glb`), made into a studio actor:

1. **Smooth surface**: the welded mesh (904 vertices, closed, genus 0) is Loop-subdivided
   ``subdivisions`` times (``igl.loop_matrix``; 3 levels: 57,730 vertices); the skin
   weights go through the same subdivision matrix, so they stay a partition of unity
   and smooth over the surface.
2. **Proportions by seed** (:func:`draw_proportions`): stature 1.62-1.92 m, leg and arm
   length factors 0.94-1.06, torso length 0.95-1.05, torso and limb girth 0.90-1.12,
   left and right alike. Each bone's rest geometry is scaled in its own frame (length
   along the bone's y axis, girth across it) about its head, and each child bone's head
   moves with its parent's scaling, so the scaled rest surface is continuous; then the
   whole body is scaled to the stature (feet on the floor).
3. **Posing by linear blend skinning with its own weights**, driven by the body model's
   pose parameters (the motions of :mod:`studiocap.simulate.motion`), retargeted: every
   bone of the rig follows one joint of the model (:data:`BONE_DRIVER`) with the world
   rotation ``Q_j`` that the model's forward kinematics gives that joint, after a fixed
   rest correction ``C_b`` that turns the rig's limbs from its own rest pose (arms 33
   degrees from the body) into the model's rest pose (the initialization pose: arms 45
   degrees from the body, legs straight): ``C_b`` is the smallest rotation taking the
   bone's rest direction to the model segment's, carried down each limb. A posed bone
   ``b`` with parent ``p`` has head ``P_b = P_p + Q_p C_p (h_b - h_p)`` and moves a rest
   point ``x`` to ``P_b + Q_b C_b (x - h_b)``; the root point (:attr:`BaseMeshActor.root_rest`)
   goes to the model's root translation.
4. **Dynamic detail on its own surface** (:meth:`BaseMeshActor.detail`), displacements
   along the rest normals before skinning: breathing (chest and belly, 5 mm, 0.25 Hz),
   muscle bulges (biceps with elbow flexion, quadriceps with knee flexion, 12 mm at full
   flexion), cloth folds (ripples travelling up and around the shirt, 7 mm; folds behind
   the knees with knee flexion, 4 mm).
5. **Texture**: the template actor's clothing albedo (:func:`studiocap.simulate.actor.clothing_albedo`),
   with its regions (hair, skin, shirt with short sleeves, trousers, belt, shoes) laid
   out on this body from its own skeleton.

Truth joints (:meth:`BaseMeshActor.frame`, FORMATS.md's 13 plus the 4 trunk joints),
all from the rig's own skeleton, carried by their bones:

- ``hip_l/_r`` (femoral head): the head of the ``thigh`` bone, the rig's hip pivot;
- ``knee`` the head of ``shin``; ``ankle`` the head of ``foot``;
- ``shoulder`` (gleno-humeral centre): the head of ``upper_arm``; ``elbow`` the head
  of ``forearm``; ``wrist`` the head of ``hand``;
- ``head`` (centre of the head): the centre of the bounding box, at rest, of the
  vertices above the skull pivot (the head of ``spine.005``) that the head bone carries
  with weight >= 0.5; carried rigidly by the head bone;
- ``root``: the midpoint of the two femoral heads raised by 2.9 % of stature (as the
  body model's root sits 5 cm above its hip centres at 1.75 m); ``spine`` the head of
  ``spine.001``; ``chest`` the head of ``spine.003``; ``neck`` the head of ``spine.004``.

The file is read in place (never copied): :func:`actors_dir` finds
``../shared/data/actors`` relative to the repository, or ``$STUDIOCAP_ACTORS_DIR``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import JOINT_NAMES, N_PARAMS, PARAM_NAMES, Skeleton, check_pose, forward_kinematics
from toolkit.checks import check_int, check_rng
from toolkit.mesh import per_vertex_normals, write_mesh

from ..actor import REGIONS, clothing_albedo
from .common import ActorFrame
from .gltf_skin import SkinnedMesh, read_skinned_glb

__all__ = [
    "ACTORS_DIR_ENV",
    "BASE_MESH_FILE",
    "BONE_DRIVER",
    "Proportions",
    "actors_dir",
    "draw_proportions",
    "BaseMeshActor",
]

#: Environment variable naming the folder of actor meshes (default ``../shared/data/actors``).
ACTORS_DIR_ENV = "STUDIOCAP_ACTORS_DIR"
#: The rigged mesh of the ``base-mesh`` actor, in :func:`actors_dir`.
BASE_MESH_FILE = "male_base_mesh.glb"

_I = {n: i for i, n in enumerate(PARAM_NAMES)}
_J = {n: i for i, n in enumerate(JOINT_NAMES)}


def actors_dir() -> Path:
    """The folder of actor meshes: ``$STUDIOCAP_ACTORS_DIR``, else ``../shared/data/actors``
    beside the repository that holds this package (it may not exist)."""
    env = os.environ.get(ACTORS_DIR_ENV)
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[3]
    return repo.parent / "shared" / "data" / "actors"


def _side(name: str) -> str:
    return "_l" if name.endswith(".L") else "_r" if name.endswith(".R") else ""


def _driver(name: str) -> str | None:
    """The model joint that drives a rig bone (metarig names), None if unknown."""
    base = name.rsplit(".", 1)[0] if name.endswith((".L", ".R")) else name
    s = _side(name)
    table = {"spine": "root", "pelvis": "root", "spine.001": "spine", "spine.002": "spine", "spine.003": "chest",
             "shoulder": "chest", "spine.004": "neck_half", "spine.005": "neck", "upper_arm": "shoulder",
             "forearm": "elbow", "hand": "wrist", "thigh": "hip", "shin": "knee", "foot": "ankle",
             "toe": "ankle"}
    if base in table:
        j = table[base]
        return j + s if s and j not in ("root", "chest") else j
    if base.startswith(("f_", "thumb")) and s:
        return "wrist" + s
    if base.startswith("heel") and s:
        return "ankle" + s
    return None


#: How each bone of the metarig is driven: the body model joint whose world rotation it
#: follows (``neck_half``: half-way between the chest's and the neck's).
BONE_DRIVER = {n: _driver(n) for n in (
    "spine", "pelvis.L", "spine.001", "spine.002", "spine.003", "shoulder.L", "spine.004", "spine.005",
    "upper_arm.L", "forearm.L", "hand.L", "thigh.L", "shin.L", "foot.L", "toe.L", "heel.02.L")}


class Proportions(NamedTuple):
    """Body proportions of a ``base-mesh`` actor.

    Attributes
    ----------
    stature_m : float
        Standing height, floor to the top of the head [m].
    leg, arm, torso : float
        Length factors of the thigh and shank, the upper arm and forearm, and the spine.
    girth_torso, girth_limbs : float
        Girth factors across the trunk's and the limbs' bones.
    """

    stature_m: float
    leg: float
    arm: float
    torso: float
    girth_torso: float
    girth_limbs: float


def draw_proportions(rng: np.random.Generator | int | None = 0) -> Proportions:
    """Seeded proportions within human ranges (module docstring, step 2)."""
    gen = check_rng(rng)
    u = gen.uniform(0.0, 1.0, 6)
    return Proportions(
        stature_m=float(1.62 + 0.30 * u[0]), leg=float(0.94 + 0.12 * u[1]), arm=float(0.94 + 0.12 * u[2]),
        torso=float(0.95 + 0.10 * u[3]), girth_torso=float(0.90 + 0.22 * u[4]), girth_limbs=float(0.90 + 0.22 * u[5]),
    )


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` to direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3)
    return Rotation.from_rotvec(axis / s * np.arctan2(s, float(a @ b))).as_matrix()


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    x = np.clip((t - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * x) ** 2


class BaseMeshActor:
    """The ``base-mesh`` actor (module docstring): rest surface, skinning, detail, texture.

    Parameters
    ----------
    path : path, optional
        The rigged ``.glb`` (default :func:`actors_dir` / :data:`BASE_MESH_FILE`).
    proportions : Proportions, optional
        Default :func:`draw_proportions` with ``rng``.
    subdivisions : int
        Loop subdivision levels (0-4; default 3, 57,730 vertices).
    rng : Generator, int or None
        Draws the proportions when not given.

    Raises
    ------
    OSError
        The mesh file is missing (one line naming it and ``$STUDIOCAP_ACTORS_DIR``).
    """

    name = "base-mesh"

    def __init__(self, path: str | os.PathLike | None = None, *, proportions: Proportions | None = None,
                 subdivisions: int = 3, rng: np.random.Generator | int | None = 0) -> None:
        import igl

        p = Path(path) if path is not None else actors_dir() / BASE_MESH_FILE
        if not p.is_file():
            raise OSError(f"{p}: the base-mesh actor's rigged mesh is missing (set ${ACTORS_DIR_ENV} to the folder "
                          f"that holds {BASE_MESH_FILE})")
        levels = check_int(subdivisions, name="subdivisions", minimum=0, maximum=4)
        mesh = _face_forward(read_skinned_glb(p))
        self.source = p
        self.proportions = draw_proportions(rng) if proportions is None else Proportions(*proportions)
        V, F, W = mesh.V, mesh.F, sp.csr_matrix(mesh.weights)
        for _ in range(levels):
            S, F = igl.loop_matrix(F, len(V))
            S = sp.csr_matrix(S)
            V, W = S @ V, S @ W
        W = sp.csr_matrix(W)
        W.data[W.data < 1e-6] = 0.0
        W.eliminate_zeros()
        W = sp.diags(1.0 / np.asarray(W.sum(axis=1)).ravel()) @ W
        self.F = np.asarray(F, dtype=np.int64)
        self.weights = sp.csr_matrix(W)
        self.bone_names = mesh.bone_names
        self.bone_parents = mesh.bone_parents
        self._R = mesh.bone_rest[:, :3, :3].copy()  # bone frames (unchanged by scaling)
        self._order_cache = self._order()  # parents before children
        heads, V = self._scale(mesh.bone_rest[:, :3, 3], V)
        self.bone_heads = heads
        self.rest_vertices = V
        self.rest_normals = per_vertex_normals(V, self.F)
        self._setup_retarget()
        self._setup_features()

    # -- set-up ---------------------------------------------------------------------
    def _bone(self, name: str) -> int:
        return self.bone_names.index(name)

    def _order(self) -> list[int]:
        order: list[int] = []
        seen: set[int] = set()

        def visit(b: int) -> None:
            if b in seen:
                return
            if self.bone_parents[b] >= 0:
                visit(int(self.bone_parents[b]))
            seen.add(b)
            order.append(b)

        for b in range(len(self.bone_names)):
            visit(b)
        return order

    def _scale(self, heads: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pr = self.proportions
        nb = len(self.bone_names)
        length, girth = np.ones(nb), np.ones(nb)
        for b, n in enumerate(self.bone_names):
            base = n.rsplit(".", 1)[0] if n.endswith((".L", ".R")) else n
            if base in ("thigh", "shin"):
                length[b], girth[b] = pr.leg, pr.girth_limbs
            elif base in ("upper_arm", "forearm"):
                length[b], girth[b] = pr.arm, pr.girth_limbs
            elif base in ("spine.001", "spine.002", "spine.003"):
                length[b], girth[b] = pr.torso, pr.girth_torso
            elif base in ("spine", "pelvis", "shoulder"):
                girth[b] = pr.girth_torso
        S = np.einsum("bij,bj,bkj->bik", self._R, np.stack([girth, length, girth], axis=1), self._R)
        new = heads.copy()
        for b in self._order_cache:
            q = self.bone_parents[b]
            if q >= 0:
                new[b] = new[q] + S[q] @ (heads[b] - heads[q])
        A = np.einsum("bij,bj->bi", S, -heads) + new  # x -> S_b x + (new_b - S_b h_b)
        M = np.concatenate([S.reshape(nb, 9), A], axis=1)
        B = self.weights @ M
        V2 = np.einsum("nij,nj->ni", B[:, :9].reshape(-1, 3, 3), V) + B[:, 9:]
        # stature: scale about the floor point under the hips, feet on the floor
        z0 = V2[:, 2].min()
        s = pr.stature_m / (V2[:, 2].max() - z0)
        hips = 0.5 * (new[self._bone("thigh.L")] + new[self._bone("thigh.R")])
        o = np.array([hips[0], hips[1], z0])
        return (new - o) * s, (V2 - o) * s

    def _setup_retarget(self) -> None:
        sk = self._model_skeleton = Skeleton.default()
        Jm = sk.joints
        h = self.bone_heads
        nb = len(self.bone_names)
        self._driver = np.zeros(nb, np.int64)
        self._half = np.zeros(nb, bool)
        C = np.repeat(np.eye(3)[None], nb, axis=0)
        for b in self._order_cache:
            d = _driver(self.bone_names[b])
            q = self.bone_parents[b]
            if d is None:  # unknown bone: follows its parent
                self._driver[b] = self._driver[q] if q >= 0 else 0
                self._half[b] = self._half[q] if q >= 0 else False
                C[b] = C[q] if q >= 0 else np.eye(3)
                continue
            self._half[b] = d == "neck_half"
            self._driver[b] = _J["neck" if self._half[b] else d]
            C[b] = C[q] if q >= 0 else np.eye(3)
        # limbs: the rig's bone directions turned onto the model's rest directions
        for s in ("L", "R"):
            m = s.lower()
            for a, b_, ja, jb in (("upper_arm", "forearm", "shoulder", "elbow"), ("forearm", "hand", "elbow", "wrist"),
                                  ("thigh", "shin", "hip", "knee"), ("shin", "foot", "knee", "ankle")):
                ia, ib = self._bone(f"{a}.{s}"), self._bone(f"{b_}.{s}")
                parent_c = C[self.bone_parents[ia]]
                target = Jm[_J[f"{jb}_{m}"]] - Jm[_J[f"{ja}_{m}"]]
                Cb = _min_rotation(parent_c @ (h[ib] - h[ia]), target) @ parent_c
                for b in self._order_cache:  # the bone and everything below it
                    if b == ia or self._descends(b, ia):
                        C[b] = Cb
        self._C = C
        hl, hr = h[self._bone("thigh.L")], h[self._bone("thigh.R")]
        self.root_rest = 0.5 * (hl + hr) + np.array([0.0, 0.0, 0.029 * self.proportions.stature_m])
        head = self._bone("spine.005")
        Wd = self.weights[:, head].toarray().ravel()
        sel = (Wd >= 0.5) & (self.rest_vertices[:, 2] >= h[head, 2])
        X = self.rest_vertices[sel]
        self.head_centre_rest = 0.5 * (X.min(axis=0) + X.max(axis=0))

    def _descends(self, b: int, a: int) -> bool:
        q = self.bone_parents[b]
        while q >= 0:
            if q == a:
                return True
            q = self.bone_parents[q]
        return False

    def _part_weights(self) -> dict[str, np.ndarray]:
        groups: dict[str, list[int]] = {}
        for b, n in enumerate(self.bone_names):
            base = n.rsplit(".", 1)[0] if n.endswith((".L", ".R")) else n
            s = _side(n)
            if base == "spine.005":
                g = "head"
            elif base == "spine.004":
                g = "neck"
            elif base in ("spine", "spine.001", "spine.002", "spine.003", "shoulder", "pelvis"):
                g = "trunk"
            elif base == "upper_arm":
                g = "upper_arm" + s
            elif base == "thigh":
                g = "thigh" + s
            elif base == "shin":
                g = "shin"
            elif base in ("foot", "toe") or base.startswith("heel"):
                g = "foot"
            else:
                g = "lower_arm"
            groups.setdefault(g, []).append(b)
        return {g: np.asarray(self.weights[:, idx].sum(axis=1)).ravel() for g, idx in groups.items()}

    def _setup_features(self) -> None:
        X, N, h = self.rest_vertices, self.rest_normals, self.bone_heads
        parts = self._part_weights()
        self._parts = parts
        self._front = N[:, 1]  # the actor faces +Y at rest
        self._axial = {}
        for s, m in (("L", "l"), ("R", "r")):
            for a, b in (("upper_arm", "forearm"), ("thigh", "shin")):
                ha, hb = h[self._bone(f"{a}.{s}")], h[self._bone(f"{b}.{s}")]
                u = hb - ha
                self._axial[f"{a}_{m}"] = (X - ha) @ u / (u @ u)
        names = list(parts)
        P = np.stack([parts[n] for n in names], axis=1)
        face_part = np.asarray(names)[np.argmax(P[self.F].mean(axis=1), axis=1)]
        st = self.proportions.stature_m / 1.75
        hips_z = 0.5 * (h[self._bone("thigh.L"), 2] + h[self._bone("thigh.R"), 2])
        ankle_z = 0.5 * (h[self._bone("foot.L"), 2] + h[self._bone("foot.R"), 2])
        heads = {k: h[self._bone(k)] for k in ("upper_arm.L", "upper_arm.R", "forearm.L", "forearm.R")}
        self._belt = (hips_z + 0.08 * st, hips_z + 0.125 * st)
        self._albedo = clothing_albedo(lambda Xq, fid: self._regions(Xq, face_part[fid], heads, ankle_z))

    def _regions(self, X: np.ndarray, part: np.ndarray, heads: dict, ankle_z: float) -> np.ndarray:
        R = {n: i for i, n in enumerate(REGIONS)}
        out = np.full(len(X), R["skin"], np.int64)
        z = X[:, 2]
        lo, hi = self._belt
        trunk = part == "trunk"
        out[trunk & (z >= hi)] = R["shirt"]
        out[trunk & (z < lo)] = R["trousers"]
        out[trunk & (z >= lo) & (z < hi)] = R["belt"]
        legs = np.isin(part, ("thigh_l", "thigh_r", "shin"))
        out[legs] = R["trousers"]
        out[(part == "foot") | (legs & (z < ankle_z + 0.035))] = R["shoes"]
        for s, m in (("L", "l"), ("R", "r")):
            v = np.flatnonzero(part == f"upper_arm_{m}")
            sh, el = heads[f"upper_arm.{s}"], heads[f"forearm.{s}"]
            u = el - sh
            frac = (X[v] - sh) @ u / (u @ u)
            out[v[frac < 0.6]] = R["shirt"]
        hd = part == "head"
        rel = X - self.head_centre_rest
        out[hd & ((rel[:, 2] > 0.02) | ((rel[:, 1] < -0.03) & (rel[:, 2] > -0.07)))] = R["hair"]
        return out

    # -- the actor interface ----------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return len(self.rest_vertices)

    @property
    def rest_points(self) -> np.ndarray:
        """Per-vertex attribute for the albedo (rest positions [m])."""
        return self.rest_vertices

    @property
    def albedo(self):
        """``toolkit.scene`` albedo callback (rest points, face ids) -> (k, 3) in [0, 1]."""
        return self._albedo

    def rest_pose(self) -> np.ndarray:
        """The model pose (35,) of the initialization pose, feet on the floor at the origin."""
        p = np.zeros(N_PARAMS)
        p[_I["root_tz"]] = self.root_rest[2]
        return p

    @property
    def leg_lengths_m(self) -> tuple[float, float]:
        """Thigh (hip to knee) and shank (knee to ankle) length at rest [m], both sides' mean."""
        h = self.bone_heads
        th = [np.linalg.norm(h[self._bone(f"shin.{s}")] - h[self._bone(f"thigh.{s}")]) for s in "LR"]
        sh = [np.linalg.norm(h[self._bone(f"foot.{s}")] - h[self._bone(f"shin.{s}")]) for s in "LR"]
        return float(np.mean(th)), float(np.mean(sh))

    def detail(self, pose: Any, *, time_s: float) -> np.ndarray:
        """Dynamic detail of one frame: displacement along the rest normals, (n,) [m]."""
        p = check_pose(pose)
        t_s = float(time_s)
        X, pa = self.rest_vertices, self._parts
        front = self._front
        d = np.zeros(len(X))
        # breathing: chest and belly swell and settle, more in front
        d += 0.005 * np.sin(2 * np.pi * 0.25 * t_s) * pa["trunk"] * (0.4 + 0.6 * np.clip(front, 0, None)) * \
            _window(X[:, 2], self._belt[1] - 0.05, self.bone_heads[self._bone("spine.004"), 2])
        for m in ("l", "r"):
            fe = np.clip(p[_I[f"elbow_{m}_rx"]] / (np.pi / 2), 0.0, 1.0)
            fk = np.clip(-p[_I[f"knee_{m}_rx"]] / (np.pi / 3), 0.0, 1.0)
            d += 0.012 * fe * pa[f"upper_arm_{m}"] * _window(self._axial[f"upper_arm_{m}"], 0.2, 0.85) * \
                np.clip(front, 0, None) ** 2
            d += 0.012 * fk * pa[f"thigh_{m}"] * _window(self._axial[f"thigh_{m}"], 0.25, 0.9) * \
                np.clip(front, 0, None) ** 2
            # folds of the trousers behind the knee
            ax = self._axial[f"thigh_{m}"]
            d += 0.004 * np.clip(-p[_I[f"knee_{m}_rx"]] / (np.pi / 2), 0, 1) * np.clip(-front, 0, None) * \
                _window(ax, 0.8, 1.2) * np.sin(2 * np.pi * ax * 12) * (pa[f"thigh_{m}"] + pa["shin"]) * \
                (np.sign(X[:, 0]) == (-1 if m == "l" else 1))
        # cloth ripples on the shirt, travelling up and around
        ang = np.arctan2(X[:, 1], X[:, 0])
        wave = np.sin(2 * np.pi * (X[:, 2] / 0.11 - 0.7 * t_s) + 2.0 * ang)
        top = self.bone_heads[self._bone("spine.003"), 2]
        d += 0.007 * wave * pa["trunk"] * _window(X[:, 2], self._belt[1], top)
        return d

    def _bone_motion(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World rotation from rest (b, 3, 3) and posed head (b, 3) of every bone, and the root point (3,)."""
        kin = forward_kinematics(self._model_skeleton, pose)
        Q = kin.rotations[self._driver].copy()
        if self._half.any():
            ch = kin.rotations[_J["chest"]]
            rel = Rotation.from_matrix(ch.T @ kin.rotations[_J["neck"]]) ** 0.5
            Q[self._half] = ch @ rel.as_matrix()
        A = Q @ self._C  # world rotation of each bone from its rest
        h = self.bone_heads
        P = np.empty_like(h)
        root = kin.positions[0]
        Qr = kin.rotations[0]
        for b in self._order_cache:
            q = self.bone_parents[b]
            P[b] = (root + Qr @ (h[b] - self.root_rest)) if q < 0 else P[q] + A[q] @ (h[b] - h[q])
        return A, P, root

    def frame(self, pose: Any, *, time_s: float = 0.0, detail: bool = True) -> ActorFrame:
        """Pose the actor: the surface with and without detail and the 17 truth joints."""
        p = check_pose(pose)
        A, P, root = self._bone_motion(p)
        nb = len(A)
        t = P - np.einsum("bij,bj->bi", A, self.bone_heads)
        B = self.weights @ np.concatenate([A.reshape(nb, 9), t], axis=1)
        M, T = B[:, :9].reshape(-1, 3, 3), B[:, 9:]
        plain = np.einsum("nij,nj->ni", M, self.rest_vertices) + T
        if detail:
            Xd = self.rest_vertices + self.detail(p, time_s=time_s)[:, None] * self.rest_normals
            V = np.einsum("nij,nj->ni", M, Xd) + T
        else:
            V = plain.copy()
        J = np.empty((len(JOINT_NAMES), 3))
        bone = {n: P[self._bone(n)] for n in self.bone_names}
        for m, s in (("l", "L"), ("r", "R")):
            for j, b in (("hip", "thigh"), ("knee", "shin"), ("ankle", "foot"), ("shoulder", "upper_arm"),
                         ("elbow", "forearm"), ("wrist", "hand")):
                J[_J[f"{j}_{m}"]] = bone[f"{b}.{s}"]
        hb = self._bone("spine.005")
        J[_J["head"]] = P[hb] + A[hb] @ (self.head_centre_rest - self.bone_heads[hb])
        J[_J["root"]] = root
        J[_J["spine"]] = bone["spine.001"]
        J[_J["chest"]] = bone["spine.003"]
        J[_J["neck"]] = bone["spine.004"]
        return ActorFrame(V=V, V_nodetail=plain, joints=J)

    def write_mesh(self, path: str | os.PathLike, V: np.ndarray) -> None:
        """Write one frame's surface as binary PLY (no labels: one closed surface)."""
        write_mesh(path, V, self.F)

    def write_truth(self, truth_dir: str | os.PathLike) -> None:
        """Nothing: the actor is not the body model, so ``truth/body.json`` is absent."""

    def description(self) -> dict:
        """What the truth records about this actor (``truth/actor.json``)."""
        return {"actor": self.name, "source": self.source.name, "vertices": self.n_vertices,
                "faces": int(len(self.F)), "proportions": {k: float(v) for k, v in self.proportions._asdict().items()}}


def _face_forward(mesh: SkinnedMesh) -> SkinnedMesh:
    """Turn the rig about +Z so that it faces +Y (toes forward) with its left (``.L``) at -X."""
    names = mesh.bone_names
    h = mesh.bone_rest[:, :3, 3]
    try:
        toe = h[names.index("toe.L")] + h[names.index("toe.R")] - h[names.index("foot.L")] - h[names.index("foot.R")]
        left = h[names.index("thigh.L")] - h[names.index("thigh.R")]
    except ValueError:
        raise ValueError("the rig must have metarig bones toe/foot/thigh .L and .R") from None
    fwd = np.array([toe[0], toe[1], 0.0])
    a = np.arctan2(fwd[1], fwd[0])
    R = Rotation.from_euler("z", np.pi / 2 - a).as_matrix()
    if (R @ left)[0] > 0:
        raise ValueError("the rig's left side (.L) is on its right: a mirrored rig")
    T = np.eye(4)
    T[:3, :3] = R
    return mesh._replace(V=mesh.V @ R.T, bone_rest=T @ mesh.bone_rest)
