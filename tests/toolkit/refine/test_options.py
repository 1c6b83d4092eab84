"""Tests of toolkit.refine.options: one options object, one set of defaults end to end."""

import dataclasses
import inspect
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from toolkit.refine import (
    DEFAULT_T_LOD,
    DisplacementWeights,
    RefineOptions,
    SeedEnergy,
    refine_options,
    refine_sequence,
    refine_surface,
    seed_displacements,
)


def test_defaults_are_the_pipelines():
    o = RefineOptions()
    assert o.t_lod == DEFAULT_T_LOD
    assert (o.stencil_radius_m, o.n_scan, o.max_polish_evaluations) == (0.008, 15, 6)
    assert o.weights == DisplacementWeights()
    assert o.uses_rim


@pytest.mark.parametrize("fn", [SeedEnergy, seed_displacements, refine_surface, refine_sequence])
def test_no_stage_carries_its_own_defaults(fn):
    # every option comes from RefineOptions: no stage has a keyword of its own for one
    names = {f.name for f in dataclasses.fields(RefineOptions)}
    params = inspect.signature(fn).parameters
    assert not names & set(params), sorted(names & set(params))
    assert params["options"].default is None


def test_refine_options_replaces_fields_and_names_unknown_ones():
    base = RefineOptions(t_lod=300.0)
    o = refine_options(base, n_scan=31)
    assert (o.t_lod, o.n_scan) == (300.0, 31) and base.n_scan == 15
    assert refine_options() == RefineOptions()
    assert refine_options(base) is base
    with pytest.raises(TypeError, match="unknown refinement option.*stencil_radius\\b"):
        refine_options(stencil_radius=0.01)
    with pytest.raises(TypeError, match="options must be a RefineOptions, got dict"):
        refine_options({"t_lod": 1.0})
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.t_lod = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seed_fraction=1.5), "seed_fraction must be <= 1"),
        (dict(t_lod=-1.0), "t_lod must be >= 0"),
        (dict(t_rim_px=float("nan")), "t_rim_px must be >= 0"),
        (dict(n_scan=1), "n_scan must be >= 2"),
        (dict(max_polish_evaluations=0), "max_polish_evaluations must be >= 1"),
        (dict(min_view_cos=1.0), r"min_view_cos must lie in \[-1, 1\)"),
        (dict(rim_cos=-0.1), r"rim_cos must lie in \[0, 1\]"),
        (dict(min_relative_gain=1.0), "min_relative_gain must be < 1"),
        (dict(laplacian="harmonic"), "laplacian"),
        (dict(constraint_weight=0.0), "constraint_weight must be > 0"),
        (dict(polish="yes"), "polish must be a bool"),
        (dict(weights=DisplacementWeights(rim=-1.0)), "weights.rim must be >= 0"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        RefineOptions(**kwargs)


def test_values_are_normalized():
    o = RefineOptions(t_rim_px=np.inf, polish=np.True_, n_scan=np.int64(7), accept_rim=0)
    assert o.t_rim_px == float("inf") and o.polish is True and o.n_scan == 7 and type(o.n_scan) is int
    assert o.accept_rim is False
    assert not RefineOptions(t_rim_px=np.inf, accept_rim=False, weights=DisplacementWeights(rim=0.0)).uses_rim


def test_seed_displacements_is_the_search_over_seed_energy():
    from test_displace import flat_fan

    from toolkit.refine import minimize_seed_energy
    from toolkit.silhouette import DistanceFields

    V, F, cam = flat_fan()
    img = np.zeros((41, 41, 3), np.uint8)
    img[:, 20:] = 200
    args = ([0], [img, img[:, ::-1].copy()], [cam, cam], [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))] * 2)
    a = seed_displacements(V, F, *args, n_scan=7, polish=False)
    b = minimize_seed_energy(SeedEnergy(V, F, *args, options=RefineOptions(n_scan=7, polish=False)))
    np.testing.assert_array_equal(a.r, b.r)
    np.testing.assert_array_equal(a.energy, b.energy)
    with pytest.raises(TypeError, match="energy must be a SeedEnergy, got list"):
        minimize_seed_energy([0.0])


def test_parse_refine_options_reads_each_field_as_its_type():
    from toolkit.refine import parse_refine_options

    o = parse_refine_options(["n_scan=31", "t_rim_px=inf", "polish=false", "laplacian=cotangent", "weights.rim=300"])
    assert o.n_scan == 31 and type(o.n_scan) is int
    assert o.t_rim_px == float("inf") and o.polish is False and o.laplacian == "cotangent"
    assert o.weights == DisplacementWeights(rim=300.0)
    assert parse_refine_options([], RefineOptions(t_lod=9.0)) == RefineOptions(t_lod=9.0)
    with pytest.raises(ValueError, match="n_scan: cannot read '3.5' as int"):
        parse_refine_options(["n_scan=3.5"])
    with pytest.raises(ValueError, match="polish: cannot read 'maybe' as bool"):
        parse_refine_options(["polish=maybe"])
    with pytest.raises(ValueError, match="must be NAME=VALUE"):
        parse_refine_options(["n_scan"])
    with pytest.raises(TypeError, match="unknown refinement option.*stencil"):
        parse_refine_options(["stencil=1"])
    with pytest.raises(TypeError, match="unknown weight 'colour'"):
        parse_refine_options(["weights.colour=1"])
    with pytest.raises(ValueError, match="n_scan must be >= 2"):
        parse_refine_options(["n_scan=1"])
