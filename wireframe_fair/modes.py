"""The run's modes as enums (one place, as build123d keeps its own): the options hold them,
and the pipeline and the constraints branch on them. Each value is the option's
spelling on the command line and in a TOML file."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["G1Mode", "Tangent", "Only", "Denoise", "Continuity", "LengthMode"]

#: ``g1``: smooth joins (by ``angle``) made G1, or only positions held
G1Mode = StrEnum("G1Mode", [("AUTO", "auto"), ("NONE", "none")])
#: ``tangent``: the common tangent line of a G1 join may turn, or is held
Tangent = StrEnum("Tangent", [("FREE", "free"), ("FIXED", "fixed")])
#: ``only``: fair the free-form curves (lines, circles, conics kept), or all
Only = StrEnum("Only", [("FREEFORM", "freeform"), ("ALL", "all")])
#: ``denoise``: noisy curves start from a smoothing estimate, or from a plain fit
Denoise = StrEnum("Denoise", [("AUTO", "auto"), ("OFF", "off")])
#: ``continuity``: smooth joins made G1, or G1 and G2 (equal curvature vectors)
Continuity = StrEnum("Continuity", [("G1", "g1"), ("G2", "g2")])
#: how ``length`` treats each faired curve's length: held, free, or in a band
LengthMode = StrEnum("LengthMode", [("KEEP", "keep"), ("FREE", "free"), ("BAND", "band")])
