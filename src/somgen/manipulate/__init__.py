"""Manipulation: objects as connected components and the paper's No-Op/Removal/Displacement/Overlap-Removal rules.

``somgen.manipulate`` is both this package and the public function (see :mod:`somgen._callable`).
"""
from .._callable import make_callable

make_callable(__name__, "somgen.manipulate.variants", "manipulate")
