"""Fairing options: one validated value shared by the API, ``fair``, ``batch`` and ``check``.

Every option can be given on the command line or in a TOML file (``--config case.toml``)
with the same names (dashes or underscores), e.g.::

    flow = "4.12"          # default: 4.12 with continuity g1, mv with g2
    continuity = "g1"      # g1 | g2: smooth joins tangent, or curvature continuous too
    steady = true
    g1 = "auto"            # auto | none
    tangent = "free"       # free | fixed
    length = "keep"        # keep | free | "5%"
    tolerance = 0.5        # model units; default: 1e-3 x model diagonal
    fix_every = 0          # 0: no interior fixed points
    fix_points = [[0, 0, 0], [10, 0, 5]]
    only = "freeform"      # freeform | all
    angle = 3.0            # degrees: joins below are smooth (G1)
    denoise = "auto"       # auto | off: noisy curves start from a smoothing estimate
    strict = false         # true: a curve no fit matches is an error, not kept exactly
    glb = "faired.glb"     # also write the 3-D scene as binary glTF (fair only, not batch)
    codepage = "cp1251"    # names held as raw 8-bit bytes (default: UTF-8, else detected)
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import UsageError
from ..modes import Continuity, Denoise, G1Mode, LengthMode, Only, Tangent

__all__ = ["FairOptions", "DEFAULT_FLOW", "G2_FLOW", "checked_codepage", "G1Mode", "Tangent",
           "Only", "Denoise", "LengthMode", "Continuity"]


#: default flow: 4.12, the gradient flow of the bending energy int k^2 ds; with the length
#: held and ends/tangents clamped its steady states are elasticae (see docs/fairing.md).
DEFAULT_FLOW = "4.12"
#: the default flow with ``continuity = "g2"``: a join holds curvature only under a
#: sixth-order flow (docs/theory.md, "The minimal-variation flow")
G2_FLOW = "mv"


@dataclass(frozen=True)
class FairOptions:
    """Options of one fairing run (see the module docstring and docs/fairing.md).
    ``flow`` None: the default of the ``continuity`` (:attr:`flow_id`)."""

    flow: str | None = None
    continuity: str = "g1"
    time: float | None = None
    steady: bool = True
    g1: str = "auto"
    tangent: str = "free"
    length: str = "keep"
    tolerance: float | None = None
    tolerance_rel: float = 1e-3
    fix_every: int = 0
    fix_points: tuple = ()
    only: str = "freeform"
    angle: float = 3.0
    denoise: str = "auto"
    rtol: float = 1e-4
    max_steps: int = 2000
    fit_tolerance: float | None = None
    fidelity: bool = True
    keep_going: bool = False
    strict: bool = False
    #: an output, not a fairing setting: where ``fair`` writes the glTF scene (None: none)
    glb: str | None = None
    codepage: str | None = None

    def __post_init__(self):
        from ..flows import get_flow

        object.__setattr__(self, "continuity", _choice("continuity", self.continuity, Continuity))
        if self.flow is not None:
            try:
                flow = get_flow(self.flow)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            object.__setattr__(self, "flow", flow.paper_id)
            if self.continuity == Continuity.G2 and flow.order < 6:
                able = ", ".join(f"{f.paper_id} ({f.name})" for f in _flows() if f.order >= 6)
                raise UsageError(f"--continuity g2 needs a sixth-order flow (curvature held at the "
                                 f"joins); flow {flow.paper_id} ({flow.name}) is order {flow.order}; "
                                 f"flows that can: {able}")
        for name, mode in (("g1", G1Mode), ("tangent", Tangent), ("only", Only), ("denoise", Denoise)):
            object.__setattr__(self, name, _choice(name, getattr(self, name), mode))
        self.length_mode()  # validates
        if self.time is not None:
            if not (float(self.time) > 0):
                raise UsageError(f"--time must be positive, got {self.time}")
            object.__setattr__(self, "steady", False)
        elif not self.steady:
            raise UsageError("give --time T or --steady")
        for name in ("tolerance", "fit_tolerance"):
            v = getattr(self, name)
            if v is not None and not (float(v) > 0):
                raise UsageError(f"--{name.replace('_', '-')} must be positive, got {v}")
        if not (0 < self.angle < 90):
            raise UsageError(f"--angle must be in (0, 90) degrees, got {self.angle}")
        if int(self.fix_every) < 0:
            raise UsageError(f"--fix-every must be >= 0, got {self.fix_every}")
        pts = tuple(tuple(float(c) for c in p) for p in self.fix_points)
        if any(len(p) != 3 for p in pts):
            raise UsageError("--fix-point needs three coordinates x,y,z")
        object.__setattr__(self, "fix_points", pts)
        if self.glb is not None:
            if not isinstance(self.glb, (str, Path)) or not str(self.glb).strip():
                raise UsageError(f"--glb must be a file name, got {self.glb!r}")
            object.__setattr__(self, "glb", str(self.glb))
        if self.codepage is not None:
            object.__setattr__(self, "codepage", checked_codepage(self.codepage))

    @property
    def flow_id(self) -> str:
        """The flow's paper id: the one given, else the continuity's default."""
        if self.flow is not None:
            return self.flow
        return G2_FLOW if self.continuity == Continuity.G2 else DEFAULT_FLOW

    def length_mode(self) -> tuple[LengthMode, float | None]:
        """``(KEEP, None)``, ``(FREE, None)`` or ``(BAND, fraction)``."""
        s = str(self.length).strip().lower()
        if s in (LengthMode.KEEP, LengthMode.FREE):
            return LengthMode(s), None
        if s.endswith("%"):
            try:
                p = float(s[:-1])
            except ValueError:
                p = -1
            if p > 0:
                return LengthMode.BAND, p / 100.0
        raise UsageError(f"--length must be keep, free or a percentage like 5%, got {self.length!r}")

    # ------------------------------------------------------------------ conversion
    def to_dict(self) -> dict:
        """Plain dict with the flow resolved; ``glb`` only when set (an output path is no
        fairing setting) and ``continuity`` only when g2, so default runs keep the keys,
        and batch option hashes, they had."""
        d = dataclasses.asdict(self)
        d["flow"] = self.flow_id
        if self.continuity == Continuity.G1:
            del d["continuity"]
        d["fix_points"] = [list(p) for p in self.fix_points]
        if d["glb"] is None:
            del d["glb"]
        return d

    @classmethod
    def from_dict(cls, data: dict, base: "FairOptions | None" = None) -> "FairOptions":
        """Options from a mapping (TOML/JSON); unknown keys are a usage error."""
        names = {f.name for f in dataclasses.fields(cls)}
        clean = {}
        for key, value in dict(data).items():
            k = str(key).replace("-", "_")
            if k not in names:
                raise UsageError(f"unknown option {key!r}; known: {', '.join(sorted(names))}")
            clean[k] = value
        start = dataclasses.asdict(base) if base is not None else {}
        start.update(clean)
        if "time" in clean and clean["time"] is not None:
            start["steady"] = False
        return cls(**start)

    @classmethod
    def from_toml(cls, path, base: "FairOptions | None" = None) -> "FairOptions":
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise UsageError("config file not found", path=p) from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise UsageError(f"not valid TOML: {exc}", path=p) from None
        data = data.get("fair", data)  # a [fair] table or top-level keys
        data = {k: v for k, v in data.items() if not isinstance(v, dict)}
        return cls.from_dict(data, base)


def _flows():
    from ..flows import FLOWS
    return FLOWS.values()


def checked_codepage(name) -> str:
    """The Python codec name of ``--codepage NAME``; UsageError when unknown (the STEP
    reader decodes names held as raw 8-bit bytes with it, docs/step-io.md)."""
    from ..step.encoding import normalize_codepage
    try:
        return normalize_codepage(name)
    except ValueError as exc:
        raise UsageError(f"--codepage: {exc}") from None


def _choice(name, value, mode):
    """``value`` as a member of the StrEnum ``mode``; UsageError naming the choices."""
    try:
        return mode(value)
    except ValueError:
        raise UsageError(f"--{name} must be one of {', '.join(m.value for m in mode)}, "
                         f"got {value!r}") from None
