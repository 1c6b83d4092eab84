"""The demo end to end on a tiny session: every stage runs and the report is written."""

from __future__ import annotations

import json

import pytest

from studiocap.demo import DemoConfig, run_demo
from studiocap.reconstruct import FitConfig
from toolkit.fit.spatio_temporal import SpatioTemporalBudgets


@pytest.mark.slow
def test_demo_runs_every_stage_and_writes_the_report(tmp_path):
    # the smallest session whose every stage still has something to do: 3 frames (2 holding
    # the init pose, 1 walking), 256 px, a one-level fit at 128 px with small budgets
    fit = FitConfig(resolution=16, fit_px=128, coarse_levels=1, skeleton_iterations=1, skeleton_evals=50,
                    stc_iterations=1, k=2, pose_evals=20, ffd_evals=20, final_sweeps=1, n_init_frames=1,
                    spatio_temporal_budgets=SpatioTemporalBudgets(scale_evals=10, offset_evals=10, surface_rounds=1,
                                                                  pose_evals=15, pose_sweeps=1))
    cfg = DemoConfig(frames=3, init_frames=2, size=(256, 256), calibration_frames=40, resolution=12, fit=fit,
                     motion="walk")
    lines: list[str] = []
    report = run_demo(tmp_path, config=cfg, progress=lines.append)
    assert report == tmp_path / "report.html" and report.is_file()
    html = report.read_text()
    for section in ("Timings", "Calibration", "Silhouettes by background subtraction", "Silhouette fit",
                    "Accuracy against the ground truth"):
        assert section in html
    assert any(line.startswith("demo [5/5]") for line in lines)
    figures = {p.name for p in (tmp_path / "figures").glob("*.png")}
    assert {"rig.png", "error_maps.png", "true_detail.png"} <= figures
    assert any(name.startswith("overlay_") for name in figures)
    doc = json.loads((tmp_path / "demo.json").read_text())
    # a tiny, barely fitted session still lands within a few cm of the truth
    assert doc["evaluation"]["joint_error_mean_m"] < 0.1
    assert min(doc["mask_iou"].values()) > 0.9
    assert (tmp_path / "recon" / "meshes").is_dir() and (tmp_path / "rig.toml").is_file()
