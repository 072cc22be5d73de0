"""The geometric flows: their laws and weak forms, assembly, time stepping, networks."""

from .laws import FLOWS, Flow, StepSystem, get_flow

__all__ = ["FLOWS", "Flow", "StepSystem", "get_flow"]
