"""Runs examples/simulate_actor.py on small sizes."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from studiocap.simulate.actors.base_mesh import ACTORS_DIR_ENV, BASE_MESH_FILE, actors_dir


@pytest.fixture(scope="module")
def example(repo_root):
    spec = importlib.util.spec_from_file_location("simulate_actor_example", repo_root / "examples" / "simulate_actor.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("actor", ["template", "base-mesh"])
def test_example_films_the_actor_from_a_hidden_camera(example, tmp_path, capsys, actor):
    if actor == "base-mesh" and not (actors_dir() / BASE_MESH_FILE).is_file():
        pytest.skip(f"{actors_dir() / BASE_MESH_FILE} absent (set ${ACTORS_DIR_ENV})")
    assert example.main(["--out", str(tmp_path), "--actor", actor, "--frames", "9", "--every", "8", "--size", "64"]) == 0
    out = capsys.readouterr().out
    assert f"{actor} actor" in out and "hidden h0" in out
    import cv2

    img = cv2.imread(str(tmp_path / "frames.png"))
    assert img.shape == (2 * 64, 2 * 64, 3)
    rows = (tmp_path / "joints.csv").read_text().splitlines()
    assert len(rows) == 3 and len(rows[1].split(",")) == 1 + 13 * 3
    assert np.isfinite([float(x) for x in rows[1].split(",")]).all()


def test_example_without_the_mesh_is_one_line(example, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(ACTORS_DIR_ENV, str(tmp_path))
    assert example.main(["--out", str(tmp_path / "o"), "--actor", "base-mesh"]) == 2
    assert BASE_MESH_FILE in capsys.readouterr().err
