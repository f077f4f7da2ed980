"""Manipulation: objects as connected components and the paper's No-Op/Removal/Displacement/Overlap-Removal rules.

The public function is :func:`somgen.manipulate` (:func:`somgen.manipulation.variants.manipulate`).
"""
