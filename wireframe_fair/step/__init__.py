"""The STEP layer: the only place OCP/build123d/cadquery are imported.

``read_step`` reads in a child process (OCCT segfaults on some inputs), ``write_step``
writes through an XCAF document and verifies by re-reading before replacing the target,
``from_shapes`` turns build123d/cadquery objects into a wireframe in process. See
docs/step-io.md.
"""

from .precheck import PrecheckInfo, precheck

__all__ = ["read_step", "write_step", "from_shapes", "precheck", "PrecheckInfo"]

_LAZY = {"read_step": "read", "write_step": "write", "from_shapes": "shapes",
         "VerifyReport": "write"}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wireframe_fair.step' has no attribute {name!r}")
