"""Export a reconstruction to the tools people already use, and a browser viewer of it.

A reconstruction output folder (FORMATS.md; the body model of Sect. 5, the refined
surface of Sect. 7) is read once into a :class:`Performance`
(:func:`read_performance`) and written by one module per format:

========== ================ ===========================================================
format     module           contents
========== ================ ===========================================================
glb        :mod:`.gltf`     skinned body, 17-joint skeleton, animation, refined surface
                            as per-frame morph targets (glTF 2.0 binary)
usd        :mod:`.usd`      time-sampled surface points and a UsdSkel skeleton
abc        :mod:`.alembic`  mesh cache (optional extra ``alembic``)
bvh        :mod:`.bvh`      skeleton motion
trc        :mod:`.trc`      the 13 joints as OpenSim/Pose2Sim markers
keypoints3d :mod:`.keypoints3d` EasyMocap-style per-frame 3D keypoints
========== ================ ===========================================================

:mod:`.viewer` writes an HTML page (three.js, offline) that plays the ``.glb``.
:mod:`.atlas` bakes a per-frame texture atlas (textured OBJ and ``.glb``; ``studiocap render --atlas``).
"""

from __future__ import annotations

import os
from pathlib import Path

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .performance import Z_UP_TO_Y_UP, Performance, read_performance

__all__ = ["FORMATS", "Performance", "Z_UP_TO_Y_UP", "export_performance", "read_performance"]

FORMATS: tuple[str, ...] = ("glb", "usd", "abc", "bvh", "trc", "keypoints3d")
"""Formats of :func:`export_performance` (``usd`` writes ``.usda``, ``.usdc`` or ``.usd``
as the target's suffix says; ``keypoints3d`` writes a folder)."""


def __getattr__(name: str) -> Any:
    # The body model (and SciPy) load on first use, not when the command line lists
    # its subcommands (``studiocap --help`` imports this package for FORMATS).
    if name in ("Performance", "Z_UP_TO_Y_UP", "read_performance"):
        from . import performance

        return getattr(performance, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def export_performance(perf: Performance, fmt: str, target: str | os.PathLike) -> Path:
    """Write a performance in one of :data:`FORMATS`.

    Parameters
    ----------
    perf : Performance
        From :func:`read_performance`.
    fmt : {'glb', 'usd', 'abc', 'bvh', 'trc', 'keypoints3d'}
    target : path
        The file to write (a folder for ``keypoints3d``); its parent is created.

    Returns
    -------
    Path
        ``target``.
    """
    from toolkit.checks import check_choice

    fmt = check_choice(fmt, FORMATS, name="fmt")
    p = Path(target)
    p.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "glb":
        from .gltf import write_glb

        write_glb(perf, p)
    elif fmt == "usd":
        from .usd import write_usd

        write_usd(perf, p)
    elif fmt == "abc":
        from .alembic import write_abc

        write_abc(perf, p)
    elif fmt == "bvh":
        from .bvh import write_bvh

        write_bvh(perf, p)
    elif fmt == "trc":
        from .trc import write_trc

        write_trc(perf, p)
    else:
        from .keypoints3d import write_keypoints3d

        write_keypoints3d(perf, p)
    return p
