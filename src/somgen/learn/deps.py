"""The one check for the ``learn`` extra."""
from __future__ import annotations

from ..errors import SomgenError


def require() -> None:
    """Import torch and stable-baselines3, or fail in one line that names the extra."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise SomgenError(None, f"learning needs torch and stable-baselines3 ({exc.name} is not installed)",
                          "pip install 'somgen[learn]'") from exc
