"""Film an actor in the simulated studio and look at it from a camera the take never had.

Usage::

    python examples/simulate_actor.py --out actor_pictures [--actor base-mesh] [--motion squat]
                                      [--frames 40] [--every 8] [--size 320] [--seed 0]

Builds the actor (``template``: the body model's own template; ``base-mesh``: the
independent rigged CC0 mesh of ``../shared/data/actors``, proportions by seed), drives it
with one of the motions of :mod:`studiocap.simulate.motion`, and renders every
``--every``-th frame in the studio from the first input camera and from the hidden camera
(:func:`studiocap.simulate.session.hidden_rig`) that ``studiocap simulate`` writes into
``truth/hidden/``. Writes ``frames.png`` (one row per frame: input view, hidden view) and
``joints.csv`` (the 13 truth joints per frame, world, metres), and prints the actor's
proportions and mesh size.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from studiocap.evaluate import REQUIRED_JOINTS
from studiocap.simulate.actors import ACTORS, make_actor
from studiocap.simulate.motion import MOTIONS, actor_motion
from studiocap.simulate.rig import studio_rig
from studiocap.simulate.session import hidden_rig
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.camera import Rig
from toolkit.scene import StudioRenderer, sensor_image

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--actor", choices=ACTORS, default="base-mesh")
    ap.add_argument("--motion", choices=MOTIONS, default="squat")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--every", type=int, default=8)
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    try:
        actor = make_actor(a.actor, rng=a.seed)
    except OSError as exc:
        print(f"simulate_actor: {exc}", file=sys.stderr)
        return 2
    rig = studio_rig(n_cameras=8, size=(a.size, a.size), rng=a.seed)
    views = Rig((rig[0],) + tuple(hidden_rig(rig, 1)))
    renderer = StudioRenderer(views)
    motion = actor_motion(a.frames, actor.rest_pose(), motion=a.motion, leg_lengths_m=actor.leg_lengths_m,
                          init_frames=4, rng=a.seed)
    a.out.mkdir(parents=True, exist_ok=True)
    rows, lines = [], ["frame," + ",".join(f"{j}_{c}" for j in REQUIRED_JOINTS for c in "xyz")]
    idx = [JOINT_NAMES.index(j) for j in REQUIRED_JOINTS]
    for f in range(0, a.frames, max(1, a.every)):
        fr = actor.frame(motion.poses[f], time_s=f / motion.fps)
        shots = renderer.render(fr.V, actor.F, albedo=actor.albedo, attributes=actor.rest_points)
        rows.append(np.hstack([sensor_image(s.radiance, noise_sigma=0.0) for s in shots]))
        lines.append(f"{f}," + ",".join(f"{x:.5f}" for x in fr.joints[idx].ravel()))
    cv2.imwrite(str(a.out / "frames.png"), np.vstack(rows)[:, :, ::-1])
    (a.out / "joints.csv").write_text("\n".join(lines) + "\n")
    info = actor.description()
    print(f"{a.actor} actor: {info['vertices']} vertices, {info['faces']} faces"
          + (f", proportions {info['proportions']}" if "proportions" in info else ""))
    print(f"wrote {a.out / 'frames.png'} ({len(rows)} frames: {views[0].name} and hidden {views[1].name}) "
          f"and {a.out / 'joints.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
