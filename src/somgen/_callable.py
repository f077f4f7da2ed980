"""Packages that are also the public function of the same name (``somgen.manipulate``, ``somgen.evaluate``).

Importing ``somgen.manipulate.variants`` binds the *package* to ``somgen.manipulate``, which would hide the
function of that name; making the package callable keeps ``somgen.manipulate(...)`` meaning the function.
"""
from __future__ import annotations

import importlib
import sys
import types


def make_callable(package: str, module: str, function: str) -> None:
    """Make ``sys.modules[package]`` forward calls to ``module.function`` (imported on first call)."""

    class _CallablePackage(types.ModuleType):
        def __call__(self, *args, **kwargs):
            return getattr(importlib.import_module(module), function)(*args, **kwargs)

    _CallablePackage.__doc__ = f"Calling this package calls :func:`{module}.{function}`."
    sys.modules[package].__class__ = _CallablePackage
