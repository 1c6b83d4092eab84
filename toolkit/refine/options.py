"""The options of the dynamic shape refinement (Sect. 7), in one object with one set of defaults.

:class:`RefineOptions` is taken by every stage of the refinement: the seed energy of
Eq. 3 (:class:`toolkit.refine.seed_energy.SeedEnergy`), the seed search
(:func:`toolkit.refine.displace.seed_displacements`), one frame
(:func:`toolkit.refine.refine.refine_surface`) and a sequence
(:func:`toolkit.refine.refine.refine_sequence`). Each of them also accepts the fields as
keyword arguments, which replace the ones of ``options``
(:func:`dataclasses.replace`), so ``refine_surface(..., t_lod=300.0)`` and
``refine_surface(..., options=RefineOptions(t_lod=300.0))`` are the same call.

The defaults are the pipeline's (``studiocap reconstruct``, the demo and
``bench/bench_refine.py`` use them as they are); where they go past the paper and why
is in :mod:`toolkit.refine.refine`. The paper's Sect. 7 as written is
``RefineOptions(t_rim_px=inf, accept_rim=False, seed_fraction=0.1,
stencil_radius_m=0.0, weights=DisplacementWeights(rim=0.0))``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ..checks import check_array, check_choice, check_int, check_nonnegative, check_positive

__all__ = ["DEFAULT_T_LOD", "DisplacementWeights", "RefineOptions", "parse_refine_options", "refine_options"]

#: Default T_LOD [(intensity level)^2, summed over RGB; see :mod:`toolkit.consistency`].
#: The paper's Fig. 5a sweeps 100..225 on its own scale. On the simulated studio (noise
#: 2 levels) E_I of the *true* surface has its 90th percentile near 100 at 1004 x 1004
#: and near 330 at 512 x 512 (texture edges, resampling). 150 flags some correct
#: vertices too; their seeds find no clearly better displacement and are held
#: (``min_relative_gain``), while the detail regions' error falls further than at 300
#: (bench/bench_refine.py, frames 8-10 at 512 x 512: 3.19 mm at 300, 3.04 mm at 150).
DEFAULT_T_LOD = 150.0


class DisplacementWeights(NamedTuple):
    """Weights of Eq. 3 and Eq. 4, each converting its term to (intensity level)^2.

    Attributes
    ----------
    color : float
        w_I, per (intensity level)^2 of E_I.
    silhouette : float
        w_S, per pixel of E_S.
    inner : float
        w_in of Eq. 4 (relative weight of the inner distance field). Small by default:
        the inner field rewards moving towards the silhouette outline in every view,
        which is only a weak cue for a surface point.
    outer : float
        w_out of Eq. 4 (relative weight of the outer distance field).
    distortion : float
        w_D, per unit of mean kappa.
    visibility : float
        w_P, per camera gained or lost.
    color_undefined : float
        E_I used where fewer than 2 cameras see the displaced vertex
        [(intensity level)^2].
    rim : float
        w_R, per px^2 of the rim term E_R (the extension of Eq. 4 described in
        :mod:`toolkit.refine.seed_energy`): a rim vertex a third of a pixel off the
        outline in one camera costs about as much as an RGB deviation of 6 levels per
        channel (3 x 6^2 = 108). 0 disables the term (the paper's Eq. 3).
    """

    color: float = 1.0
    silhouette: float = 50.0
    inner: float = 0.02
    outer: float = 1.0
    distortion: float = 5.0
    visibility: float = 20.0
    color_undefined: float = 1e5
    rim: float = 1000.0


@dataclass(frozen=True)
class RefineOptions:
    """Every option of the refinement, checked on construction.

    Attributes
    ----------
    t_lod : float, default DEFAULT_T_LOD
        T_LOD [(intensity level)^2, summed over RGB], >= 0: vertices with E_I > t_lod
        are refined (Sect. 7.1). Smaller values refine more of the surface.
    seed_fraction : float, default 1.0
        M / N, seeds per patch vertex, in (0, 1] (the paper's 0.1); at least one seed
        per patch.
    min_region_size : int, default 3
        Patches with fewer vertices are left alone, >= 1.
    weights : DisplacementWeights
        The weights of Eq. 3, each >= 0.
    max_displacement_m : float, default 0.015
        Search range of the seed displacements, ``+-`` [m], > 0.
    min_view_cos : float, default 0.3
        In [-1, 1). A camera counts as seeing a vertex (for E_I, Eqs. 1-2, and in
        Eq. 3, with the moved normal) only if the cosine between the vertex normal and
        the direction to the camera exceeds this: grazing views sample the silhouette
        rim, where pixels mix body and background.
    min_cameras : int, default 2
        Fewest cameras that must see a vertex for its E_I to be measured (Eqs. 1-2),
        >= 1; vertices seen by fewer are never classified inconsistent.
    stencil_radius_m : float, default 0.008
        E_I of the seed search averaged over the vertex and ``stencil_points`` points on
        a circle of this radius [m] in its tangent plane (moved with it), >= 0; 0 is
        the paper's single point. 8 mm is about a pixel on the actor at 512 x 512 and
        4 m; a small window is far less ambiguous on textured cloth.
    stencil_points : int, default 6
        Points on the stencil's circle, >= 3.
    rim_cos : float, default 0.5
        In [0, 1]. Camera ``i`` is a *rim camera* of a vertex where ``|cos|`` of the
        angle between its normal and the direction to the camera is below this (see
        :func:`toolkit.refine.rim.rim_cameras`).
    rim_max_px : float, default 5.0
        [px], > 0: a rim camera's projection must lie this close to the outline.
    t_rim_px : float, default 0.3
        Silhouette inconsistency [px], >= 0 (inf allowed): a vertex that lies more than
        this off the outline in one of its rim cameras is refined as well as the
        colour-inconsistent ones. ``inf`` classifies by colour alone (Sect. 7.1).
    n_scan : int, default 15
        Displacements of the coarse scan over ``[-max, +max]``, >= 2 (an odd number
        includes ``r = 0``): steps of about 2 mm. A finer scan (31) changed the figures
        of ``bench/bench_refine.py`` by under 0.01 mm and cost twice the time.
    polish : bool, default True
        Refine the scan's best value with nlopt ``LD_LBFGS`` within one scan step.
    max_polish_evaluations : int, default 6
        Evaluation budget of the polish, >= 1 (each evaluation covers every seed). A
        longer polish (30) changed the figures by under 0.01 mm.
    min_relative_gain : float, default 0.2
        In [0, 1): a seed keeps its displacement only if it lowers the seed's energy
        (Eq. 3) by at least this fraction; otherwise it stays (r = 0).
    min_gain : float, default 0.0
        The same as an absolute lowering of Eq. 3 [(intensity level)^2], >= 0 (both
        must hold): on weakly textured surface a relative gain alone accepts noise.
    accept_rim : bool, default True
        Seeds with a rim camera keep their displacement whatever the gain: the
        outline measures them directly (the rim term E_R).
    laplacian : {'umbrella', 'cotangent'}, default 'umbrella'
        Operator of the Laplace interpolation (Eq. 7 by default).
    constraint_weight : float, default 10.0
        w_i of the seed constraints (Eq. 9), relative to the Laplacian rows, > 0.
    """

    t_lod: float = DEFAULT_T_LOD
    seed_fraction: float = 1.0
    min_region_size: int = 3
    weights: DisplacementWeights = field(default_factory=DisplacementWeights)
    max_displacement_m: float = 0.015
    min_view_cos: float = 0.3
    min_cameras: int = 2
    stencil_radius_m: float = 0.008
    stencil_points: int = 6
    rim_cos: float = 0.5
    rim_max_px: float = 5.0
    t_rim_px: float = 0.3
    n_scan: int = 15
    polish: bool = True
    max_polish_evaluations: int = 6
    min_relative_gain: float = 0.2
    min_gain: float = 0.0
    accept_rim: bool = True
    laplacian: str = "umbrella"
    constraint_weight: float = 10.0

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("t_lod", check_nonnegative(self.t_lod, name="t_lod"))
        frac = check_positive(self.seed_fraction, name="seed_fraction")
        if frac > 1:
            raise ValueError(f"seed_fraction must be <= 1, got {self.seed_fraction}")
        put("seed_fraction", frac)
        put("min_region_size", check_int(self.min_region_size, name="min_region_size", minimum=1))
        if not isinstance(self.weights, DisplacementWeights):
            raise TypeError(f"weights must be a DisplacementWeights, got {type(self.weights).__name__}")
        for k, v in self.weights._asdict().items():
            check_nonnegative(v, name=f"weights.{k}")
        put("max_displacement_m", check_positive(self.max_displacement_m, name="max_displacement_m"))
        cos = float(check_array(self.min_view_cos, name="min_view_cos", shape=()))
        if not -1.0 <= cos < 1.0:
            raise ValueError(f"min_view_cos must lie in [-1, 1), got {self.min_view_cos}")
        put("min_view_cos", cos)
        put("min_cameras", check_int(self.min_cameras, name="min_cameras", minimum=1))
        put("stencil_radius_m", check_nonnegative(self.stencil_radius_m, name="stencil_radius_m"))
        put("stencil_points", check_int(self.stencil_points, name="stencil_points", minimum=3))
        rc = float(check_array(self.rim_cos, name="rim_cos", shape=()))
        if not 0.0 <= rc <= 1.0:
            raise ValueError(f"rim_cos must lie in [0, 1], got {self.rim_cos}")
        put("rim_cos", rc)
        put("rim_max_px", check_positive(self.rim_max_px, name="rim_max_px"))
        t_rim = float(check_array(self.t_rim_px, name="t_rim_px", shape=(), finite=False))
        if not t_rim >= 0:  # NaN fails too
            raise ValueError(f"t_rim_px must be >= 0, got {self.t_rim_px}")
        put("t_rim_px", t_rim)
        put("n_scan", check_int(self.n_scan, name="n_scan", minimum=2))
        put("polish", _check_bool(self.polish, "polish"))
        put("max_polish_evaluations", check_int(self.max_polish_evaluations, name="max_polish_evaluations", minimum=1))
        gain = check_nonnegative(self.min_relative_gain, name="min_relative_gain")
        if gain >= 1:
            raise ValueError(f"min_relative_gain must be < 1, got {self.min_relative_gain}")
        put("min_relative_gain", gain)
        put("min_gain", check_nonnegative(self.min_gain, name="min_gain"))
        put("accept_rim", _check_bool(self.accept_rim, "accept_rim"))
        put("laplacian", check_choice(self.laplacian, ("umbrella", "cotangent"), name="laplacian"))
        put("constraint_weight", check_positive(self.constraint_weight, name="constraint_weight"))

    @property
    def uses_rim(self) -> bool:
        """Whether any part of the rim term is on (classification, acceptance or E_R)."""
        return bool(math.isfinite(self.t_rim_px) or self.accept_rim or self.weights.rim > 0)


def _check_bool(x: Any, name: str) -> bool:
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, (int, np.integer)) and x in (0, 1)):
        return bool(x)
    raise TypeError(f"{name} must be a bool, got {x!r}")


def refine_options(options: RefineOptions | None = None, **changes: Any) -> RefineOptions:
    """``options`` (default :class:`RefineOptions`) with the fields in ``changes`` replaced.

    Raises
    ------
    TypeError
        ``options`` is not a RefineOptions, or a change names no field of it.
    ValueError
        A changed value is out of range (named).
    """
    if options is None:
        options = RefineOptions()
    elif not isinstance(options, RefineOptions):
        raise TypeError(f"options must be a RefineOptions, got {type(options).__name__}")
    if not changes:
        return options
    names = {f.name for f in dataclasses.fields(RefineOptions)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise TypeError(f"unknown refinement option(s) {', '.join(unknown)}; the fields of RefineOptions are {', '.join(sorted(names))}")
    return dataclasses.replace(options, **changes)


_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


def _parse_value(text: str, kind: type, name: str) -> Any:
    t = text.strip()
    try:
        if kind is bool:
            if t.lower() in _TRUE + _FALSE:
                return t.lower() in _TRUE
            raise ValueError
        return kind(t)
    except ValueError:
        raise ValueError(f"{name}: cannot read {text!r} as {kind.__name__}") from None


def parse_refine_options(assignments: Sequence[str], options: RefineOptions | None = None) -> RefineOptions:
    """``options`` with fields set from ``NAME=VALUE`` texts, as command lines give them.

    Each value is read as the type of its field (``n_scan=31`` an int, ``t_rim_px=inf`` a
    float, ``polish=false`` a bool); ``weights.NAME=VALUE`` sets one field of the
    :class:`DisplacementWeights`.

    Parameters
    ----------
    assignments : sequence of str
        ``NAME=VALUE`` texts.
    options : RefineOptions, optional
        The options to change (default :class:`RefineOptions`).

    Returns
    -------
    RefineOptions

    Raises
    ------
    TypeError
        An unknown option or weight (named).
    ValueError
        Text without ``=``, a value that is not of its field's type, or out of range.
    """
    base = refine_options(options)
    kinds = {f.name: type(getattr(base, f.name)) for f in dataclasses.fields(RefineOptions)}
    changes: dict[str, Any] = {}
    weights: dict[str, float] = {}
    for text in assignments:
        name, sep, value = str(text).partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"option {text!r} must be NAME=VALUE")
        if name.startswith("weights."):
            w = name[len("weights."):]
            if w not in DisplacementWeights._fields:
                raise TypeError(f"unknown weight {w!r}; the fields of DisplacementWeights are {', '.join(DisplacementWeights._fields)}")
            weights[w] = _parse_value(value, float, name)
        elif name in kinds and name != "weights":
            changes[name] = _parse_value(value, kinds[name], name)
        else:
            changes[name] = value  # refine_options names the unknown option
    if weights:
        changes["weights"] = base.weights._replace(**weights)
    return refine_options(base, **changes)
