"""The two-step calibration example (intrinsics alone, then the rig with them held) on small simulated sessions."""

from __future__ import annotations

import importlib.util

from toolkit.rig_file import read_rig


def test_two_steps_on_simulated_sessions(repo_root, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("two_steps", repo_root / "examples" / "calibrate_in_two_steps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--cameras", "2", "--size", "360", "--frames", "30"]) == 0
    out = capsys.readouterr().out
    assert "intrinsics held as given" in out and "against the true rig" in out
    assert read_rig(tmp_path / "rig.toml").names == ["c0", "c1"]
    assert read_rig(tmp_path / "intrinsics.toml").metadata.get("intrinsics_only") == "true"
