"""Test-only stand-in for magnum (no wheels for Python 3.11): the names habitat-lab touches at import time.

Plain classes, never MagicMock, so habitat can subclass and annotate with them. Nothing here computes.
"""
import math as _math


class _Value:
    """Base for the vector/matrix stand-ins: accepts any constructor arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args = args


class Vector2(_Value):
    pass


class Vector3(_Value):
    @classmethod
    def zero_init(cls) -> "Vector3":
        return cls(0.0, 0.0, 0.0)

    @classmethod
    def x_axis(cls, length: float = 1.0) -> "Vector3":
        return cls(length, 0.0, 0.0)

    @classmethod
    def y_axis(cls, length: float = 1.0) -> "Vector3":
        return cls(0.0, length, 0.0)

    @classmethod
    def z_axis(cls, length: float = 1.0) -> "Vector3":
        return cls(0.0, 0.0, length)


class Vector4(_Value):
    pass


class Color3(_Value):
    pass


class Color4(_Value):
    @classmethod
    def red(cls) -> "Color4":
        return cls(1.0, 0.0, 0.0, 1.0)

    @classmethod
    def green(cls) -> "Color4":
        return cls(0.0, 1.0, 0.0, 1.0)

    @classmethod
    def blue(cls) -> "Color4":
        return cls(0.0, 0.0, 1.0, 1.0)

    @classmethod
    def magenta(cls) -> "Color4":
        return cls(1.0, 0.0, 1.0, 1.0)

    @classmethod
    def yellow(cls) -> "Color4":
        return cls(1.0, 1.0, 0.0, 1.0)

    @classmethod
    def cyan(cls) -> "Color4":
        return cls(0.0, 1.0, 1.0, 1.0)


class Matrix3(_Value):
    pass


class Matrix4(_Value):
    @classmethod
    def identity_init(cls) -> "Matrix4":
        return cls()


class Quaternion(_Value):
    pass


class Range2D(_Value):
    pass


class Range3D(_Value):
    pass


class Rad(float):
    pass


class Deg(float):
    pass


class MutableImageView2D(_Value):
    pass


class _Namespace:
    """A submodule-like namespace (``mn.trade``, ``mn.math``...)."""


def _absent(*args, **kwargs):
    raise NotImplementedError("magnum stand-in: not available in the tests")


class _ImporterManager(_Value):
    pass


class _MeshData(_Value):
    pass


class _MeshAttribute:
    POSITION = 0
    INDEX = 1


class _SceneField:
    MESH = 0
    PARENT = 1
    TRANSFORMATION = 2


trade = _Namespace()
trade.ImporterManager = _ImporterManager
trade.MeshData = _MeshData
trade.MeshAttribute = _MeshAttribute
trade.SceneField = _SceneField

math = _Namespace()
math.pi = _math.pi
math.inf = _math.inf
for _name in ("angle", "cross", "dot", "fmod", "max", "min"):
    setattr(math, _name, _absent)

meshtools = _Namespace()
meshtools.InterleaveFlags = type("InterleaveFlags", (), {"NONE": 0})
for _name in ("filter_only_attributes", "generate_indices", "interleave", "transform"):
    setattr(meshtools, _name, _absent)

scenetools = _Namespace()
scenetools.absolute_field_transformations3d = _absent
