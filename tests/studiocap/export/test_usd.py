"""Tests of studiocap.export.usd: the USD stage, its validation and round trip."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'studiocap[export]')")

from studiocap.export.usd import joint_paths, read_usd, write_usd  # noqa: E402

from .conftest import FRAMES  # noqa: E402


def _validation_errors(path) -> list[str]:
    """Errors of every registered UsdValidation validator (usd-core's successor of the
    Python ComplianceChecker, which usd-core 25+ no longer ships), plus the
    ComplianceChecker's where the installed usd-core still has it."""
    from pxr import Usd, UsdUtils, UsdValidation

    errors = []
    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker()
        checker.CheckCompliance(str(path))
        errors += list(checker.GetErrors()) + list(checker.GetFailedChecks())
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    ctx = UsdValidation.ValidationContext(validators)
    errors += [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(Usd.Stage.Open(str(path)))]
    return errors


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_round_trip_and_validation(perf, tmp_path, suffix):
    p = tmp_path / f"p{suffix}"
    write_usd(perf, p)
    times, V, F, J = read_usd(p)
    assert times.tolist() == list(range(FRAMES))
    np.testing.assert_array_equal(F, perf.faces)
    assert np.abs(V - perf.vertices).max() < 1e-6
    assert np.abs(J - perf.joints).max() < 1e-3
    assert _validation_errors(p) == []


def test_stage_metadata(perf, tmp_path):
    from pxr import Usd, UsdGeom

    p = tmp_path / "p.usda"
    write_usd(perf, p)
    stage = Usd.Stage.Open(str(p))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 25.0
    assert stage.GetDefaultPrim().GetPath() == "/Performance"
    assert "root/spine/chest/neck/head" in joint_paths()


def test_validation_catches_missing_metadata(perf, tmp_path):
    from pxr import Usd

    p = tmp_path / "p.usda"
    write_usd(perf, p)
    stage = Usd.Stage.Open(str(p))
    stage.GetRootLayer().ClearDefaultPrim()
    stage.GetRootLayer().Save()
    assert _validation_errors(p)


def test_bad_suffix(perf, tmp_path):
    with pytest.raises(ValueError, match=r"\.usda, \.usdc or \.usd"):
        write_usd(perf, tmp_path / "p.txt")
