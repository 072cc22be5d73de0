"""All tolerances in one documented place (trimesh style).

``TOL`` is the process-wide default. Tests switch ``TOL.strict`` on, which enables
expensive invariant checks (finite values after every step, constraint residuals,
knot monotonicity) that raise instead of silently continuing.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tolerances", "TOL"]


@dataclass
class Tolerances:
    #: Relative zero for lengths (fraction of a curve's size).
    zero: float = 1e-12
    #: Joins: end points closer than ``merge`` x model diagonal become one vertex.
    merge: float = 1e-6
    #: Joins: tangent angle (degrees) below which a join is classified smooth (G1).
    smooth_angle_deg: float = 3.0
    #: STEP fit: default maximum deviation of a fitted B-spline, x model diagonal.
    fit: float = 1e-6
    #: STEP write verification: re-read geometry must match to this, relative.
    verify: float = 1e-9
    #: Flows: default relative accuracy of adaptive time stepping.
    rtol: float = 1e-6
    #: Flows: a run blows up when the curve grows beyond this many times its size.
    blowup_growth: float = 1e3
    #: Flows: the curve is re-parametrised when max|x'|/min|x'| exceeds this.
    speed_ratio: float = 4.0
    #: Strict mode: extra invariant checks (tests turn this on).
    strict: bool = False


TOL = Tolerances()
