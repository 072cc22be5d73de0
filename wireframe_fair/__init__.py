"""wireframe_fair: B-spline wireframe fairing with the geometric flows of Xu & Yang 2014.

``import wireframe_fair`` stays light: numpy/scipy only. The STEP layer (OCP, build123d,
cadquery) and the report layer (matplotlib) are imported on first use.
"""

from .curves.bspline import BSplineCurve
from .curves.nurbs import NurbsData
from .errors import (ConstraintError, FairingFailed, FlowBlowUp, InvalidInput,
                     UnreadableInput, UsageError, WireframeFairError, WriteFailed)
from .model.wireframe import CurveRecord, Wireframe
from .tolerances import TOL, Tolerances

__version__ = "0.1.0"

_LAZY = {
    "FLOWS": ("flows.laws", "FLOWS"),
    "Flow": ("flows.laws", "Flow"),
    "get_flow": ("flows.laws", "get_flow"),
    "evolve": ("flows.stepping", "evolve"),
    "steps": ("flows.stepping", "steps"),
    "read_step": ("step", "read_step"),
    "write_step": ("step", "write_step"),
    "from_shapes": ("step", "from_shapes"),
    "fair": ("pipeline.fairing", "fair"),
    "fair_file": ("pipeline.fair_file", "fair_file"),
    "batch": ("batching.api", "batch"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{mod}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wireframe_fair' has no attribute {name!r}")


__all__ = ["BSplineCurve", "NurbsData", "CurveRecord", "Wireframe", "TOL", "Tolerances",
           "WireframeFairError", "UsageError", "UnreadableInput", "InvalidInput",
           "WriteFailed", "FairingFailed", "FlowBlowUp", "ConstraintError", *_LAZY]
