"""Benchmark: exporting 24 frames in every format; file sizes; round-trip errors; validator.

For body models of the demo's resolution (24), the fit's default (32) and the finest
(64), writes a synthetic reconstruction output of 24 frames
(:func:`studiocap.export.sample.write_sample_output`), then per format the median over
repeats of reading the folder plus writing the file (what ``studiocap export`` does
after its imports) [s], the file size [MB], and the largest round-trip errors of the
vertices [m] and joints [mm]. With node and the npm gltf-validator installed, also the
validator's error and warning counts for the .glb. Budgets (issue 17): <= 5 s per format
on 2 cores; the .glb of 24 frames at the demo's size < 20 MB.

Run: ``.venv/bin/python bench/bench_export.py [repeats] [resolutions, e.g. 24,32,64]``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from studiocap.export import export_performance, read_performance
from studiocap.export.alembic import have_alembic
from studiocap.export.sample import write_sample_output
from studiocap.export.viewer import node_modules_dir
from toolkit.body import JOINT_NAMES

FRAMES = 24
TARGETS = {"glb": "p.glb", "usd": "p.usdc", "abc": "p.abc", "bvh": "p.bvh", "trc": "p.trc", "keypoints3d": "kp"}


def size_mb(p: Path) -> float:
    return (sum(f.stat().st_size for f in p.glob("*")) if p.is_dir() else p.stat().st_size) / 1e6


def round_trip(fmt: str, p: Path, perf) -> tuple[float, float]:
    """(max vertex error [m] or nan, max joint error [mm] or nan)."""
    nan = float("nan")
    if fmt == "glb":
        from studiocap.export.gltf import read_glb

        b = read_glb(p)
        return float(np.abs(b.vertices - perf.vertices).max()), 1e3 * float(np.abs(b.joints - perf.joints).max())
    if fmt == "usd":
        from studiocap.export.usd import read_usd

        _, V, _, J = read_usd(p)
        return float(np.abs(V - perf.vertices).max()), 1e3 * float(np.abs(J - perf.joints).max())
    if fmt == "abc":
        from studiocap.export.alembic import read_abc

        return float(np.abs(read_abc(p)[1] - perf.vertices).max()), nan
    if fmt == "trc":
        from studiocap.export.trc import MARKER_JOINTS, read_trc

        M = read_trc(p)[2]
        return nan, 1e3 * float(np.abs(M - perf.joints[:, [JOINT_NAMES.index(j) for j in MARKER_JOINTS]]).max())
    return nan, nan


def validate(p: Path) -> str:
    node, pkg = shutil.which("node"), node_modules_dir() / "gltf-validator"
    if node is None or not (pkg / "index.js").is_file():
        return "validator not installed"
    js = ("const v=require(process.argv[1]);v.validateBytes(new Uint8Array(require('fs').readFileSync(process.argv[2])))"
          ".then(r=>console.log(JSON.stringify(r.issues)))")
    r = json.loads(subprocess.run([node, "-e", js, str(pkg), str(p)], capture_output=True, text=True, check=True).stdout)
    msgs = sorted({m["code"] for m in r["messages"]})
    return f"validator: {r['numErrors']} errors, {r['numWarnings']} warnings, {r['numInfos']} infos, {r['numHints']} hints {msgs}"


def main(repeats: int = 3, resolutions: tuple[int, ...] = (24, 32, 64)) -> None:
    print(f"{FRAMES} frames; median of {repeats} runs of read_performance + write; machine: this VM")
    for res in resolutions:
        with tempfile.TemporaryDirectory(prefix="bench_export_") as tmp:
            recon = write_sample_output(Path(tmp) / "recon", frames=FRAMES, resolution=res)
            t0 = time.perf_counter()
            perf = read_performance(recon)
            load_s = time.perf_counter() - t0
            print(f"\nresolution {res}: {perf.model.n_vertices} vertices, {len(perf.faces)} triangles; load {load_s:.2f} s")
            for fmt, name in TARGETS.items():
                if fmt == "abc" and not have_alembic():
                    print(f"  {fmt:12s} skipped: alembic3d not installed")
                    continue
                target = Path(tmp) / name
                ts = []
                for _ in range(repeats):
                    if target.is_dir():
                        shutil.rmtree(target)
                    t0 = time.perf_counter()
                    export_performance(read_performance(recon), fmt, target)
                    ts.append(time.perf_counter() - t0)
                ve, je = round_trip(fmt, target, perf)
                med = float(np.median(ts))
                extra = f"  vertices {ve:.1e} m" if ve == ve else ""
                extra += f"  joints {je:.1e} mm" if je == je else ""
                print(f"  {fmt:12s} {med:6.2f} s ({'met' if med <= 5 else 'NOT met'})  {size_mb(target):8.3f} MB{extra}")
                if fmt == "glb":
                    print(f"  {'':12s} {validate(target)}; < 20 MB: {'met' if size_mb(target) < 20 else 'NOT met'}")


if __name__ == "__main__":
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    ress = tuple(int(x) for x in sys.argv[2].split(",")) if len(sys.argv) > 2 else (24, 32, 64)
    main(reps, ress)
