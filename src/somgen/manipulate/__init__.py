"""Manipulation: objects as connected components and the paper's No-Op/Removal/Displacement/Overlap-Removal rules.

``somgen.manipulate`` is both this package and the public function: importing a submodule binds the
package to the name ``manipulate`` on ``somgen``, so the package itself is made callable and forwards
to :func:`somgen.manipulate.variants.manipulate`.
"""
from __future__ import annotations

import sys
import types


class _CallableModule(types.ModuleType):
    def __call__(self, *args, **kwargs):
        from .variants import manipulate

        return manipulate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
