"""Fixtures of the exporter tests: a small synthetic reconstruction output, read once."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from studiocap.export import read_performance
from studiocap.export.sample import write_sample_output
from studiocap.export.viewer import node_modules_dir

FRAMES = 6


@pytest.fixture(scope="session")
def recon(tmp_path_factory) -> Path:
    """A reconstruction output folder of 6 frames of a coarse body (598 vertices)."""
    return write_sample_output(tmp_path_factory.mktemp("recon") / "out", frames=FRAMES, resolution=12, rng=3)


@pytest.fixture(scope="session")
def perf(recon):
    return read_performance(recon)


@pytest.fixture(scope="session")
def recon_colored(recon, tmp_path_factory) -> Path:
    """The same folder with vertex colours in every ``meshes/`` PLY (written by Open3D)."""
    import open3d as o3d

    out = tmp_path_factory.mktemp("coloured") / "out"
    shutil.copytree(recon, out)
    for p in sorted((out / "meshes").glob("*.ply")):
        m = o3d.io.read_triangle_mesh(str(p))
        V = np.asarray(m.vertices)
        m.vertex_colors = o3d.utility.Vector3dVector(np.clip((V - V.min(0)) / np.ptp(V, 0), 0, 1))
        assert o3d.io.write_triangle_mesh(str(p), m, write_ascii=False)
    return out


@pytest.fixture(scope="session")
def gltf_validator():
    """Run the Khronos glTF validator (npm ``gltf-validator``) on a file; returns its report."""
    node = shutil.which("node")
    pkg = node_modules_dir() / "gltf-validator"
    if node is None:
        pytest.skip("node is not installed (bash scripts/setup.sh installs nodejs)")
    if not (pkg / "index.js").is_file():
        pytest.skip(f"gltf-validator not installed at {pkg} (bash scripts/setup.sh installs it from npm)")
    script = (
        "const v = require(process.argv[1]); const fs = require('fs');"
        "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])), {maxIssues: 100})"
        ".then(r => console.log(JSON.stringify(r.issues))).catch(e => { console.error(e); process.exit(1); });"
    )

    def run(path) -> dict:
        res = subprocess.run([node, "-e", script, str(pkg), str(path)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout)

    return run
