"""Tests of examples/render_body_model.py (run small: coarse body, tiny views)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from toolkit.body import BodyModel, BodyShape
from toolkit.mesh import read_vertex_labels

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "render_body_model.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("render_body_model", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_writes_four_views_per_pose(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--resolution", "8", "--size", "40"]) == 0
    names = sorted(p.stem for p in tmp_path.glob("*.png"))
    assert names == ["crouch", "rest", "walk", "wave"]
    for name in names:
        img = cv2.imread(str(tmp_path / f"{name}.png"))
        assert img.shape == (40, 160, 3)
        for k in range(4):  # the body shows in every view, the background around it
            view = img[:, 40 * k : 40 * (k + 1)]
            body = np.any(view != 235, axis=2)
            assert 10 < body.sum() < 0.6 * body.size, (name, k)
    labels = read_vertex_labels(tmp_path / "rest.ply", name="segment")
    assert labels is not None and set(labels.tolist()) == set(range(16))
    assert "rest.png" in capsys.readouterr().out


def test_example_poses_within_limits_and_on_floor(example):
    from toolkit.body import within_limits

    model = BodyModel(8)
    shape = BodyShape.identity(model)
    poses = example.example_poses(model, shape)
    assert set(poses) == {"rest", "walk", "wave", "crouch"}
    for name, p in poses.items():
        assert within_limits(p).all(), name
        assert model.evaluate(shape, p).V[:, 2].min() > -0.03, name  # no pose sinks into the floor


def test_shade_depth_background_and_lit(example):
    cam = example.four_views(size=24)[0]
    depth = np.full((24, 24), np.inf)
    depth[8:16, 8:16] = 4.0
    img = example.shade_depth(depth, cam)
    assert np.all(img[0, 0] == 235)
    assert np.all(img[12, 12] != 235)


def test_bad_arguments_exit_2(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--resolution", "3"]) == 2
    assert "resolution must be >= 8" in capsys.readouterr().err
    assert example.main(["--out", str(tmp_path), "--size", "4"]) == 2
