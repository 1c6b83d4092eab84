"""Tests of studiocap.export.alembic: the Alembic mesh cache round trip (optional extra)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("alembic3d", reason="alembic3d is not installed (pip install 'studiocap[alembic]')")

from studiocap.export.alembic import read_abc, write_abc  # noqa: E402

from .conftest import FRAMES  # noqa: E402


def test_round_trip(perf, tmp_path):
    p = tmp_path / "p.abc"
    write_abc(perf, p)
    times, V, F = read_abc(p)
    assert times == pytest.approx(np.arange(FRAMES) / 25.0)
    np.testing.assert_array_equal(F, perf.faces)
    assert np.abs(V - perf.vertices).max() < 1e-6


def test_y_up_and_clockwise(perf, tmp_path):
    import alembic3d

    p = tmp_path / "p.abc"
    write_abc(perf, p)
    mesh = alembic3d.AbcGeom.IPolyMesh(alembic3d.Abc.IArchive(str(p)).getTop().getChild("body"),
                                       alembic3d.Abc.WrapExistingFlag.kWrapExisting)
    s = mesh.getSchema().getValue(alembic3d.Abc.ISampleSelector(0.0))
    P = np.array(s.getPositions())
    np.testing.assert_allclose(P[:, 1], perf.vertices[0][:, 2], atol=1e-6)  # +Y up
    first = np.array(s.getFaceIndices())[:3]
    assert first.tolist() == perf.faces[0, ::-1].tolist()


def test_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such Alembic file"):
        read_abc(tmp_path / "absent.abc")
