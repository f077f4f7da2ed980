"""Policies from outside somgen, run by ``somgen agent --policy SPEC`` through :mod:`somgen.env`.

``SPEC`` is ``module:Name`` (an importable module, or a ``path/to/file.py``) or ``learned:RUN/model.zip``
(a model written by ``somgen train``). The protocol (docs/agents.md):

- ``act(observation) -> action``: the observation is the environment's ``(8, G, G)`` uint8 array; the
  action an element of its action space (``Discrete(3)`` or ``MultiDiscrete([G, G])``);
- optional ``env_kwargs`` (dict): settings of :class:`somgen.env.SpotTheDifferenceEnv` the policy expects
  (``action_mode``, ``obs_size``, ``local_scale``, ``goal_every``; default ``action_mode="low"``);
- optional ``reset(observation, info)``: called at the start of every episode.

``Name`` may be a class (instantiated without arguments) or a ready object.
"""
from __future__ import annotations

import importlib
import importlib.util
import json
from pathlib import Path

from ..errors import SomgenError
from .depth import DepthOptions, options_or_som_camera

ENV_KEYS = ("action_mode", "obs_size", "local_scale", "goal_every")


def is_plugin(spec: str) -> bool:
    """Whether ``spec`` names a plug-in policy (``module:Name`` or ``learned:PATH``) rather than a baseline."""
    return isinstance(spec, str) and ":" in spec


def load_policy(spec: str):
    """The policy object that ``spec`` names (see the module docstring)."""
    module_name, _, name = spec.partition(":")
    if module_name == "learned":
        return LearnedPolicy(name)
    try:
        if module_name.endswith(".py"):
            path = Path(module_name)
            if not path.is_file():
                raise SomgenError(path, "policy file not found", "pass policy=path/to/file.py:Class", ("policy",))
            mod_spec = importlib.util.spec_from_file_location(path.stem, path)
            assert mod_spec is not None and mod_spec.loader is not None, "a .py path always has a loader"
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except ImportError as exc:
        raise SomgenError(None, f"cannot import the policy module {module_name!r} ({exc})",
                          "install it or put it on PYTHONPATH, or pass path/to/file.py:Class") from exc
    if not hasattr(module, name):
        raise SomgenError(None, f"module {module_name!r} has no {name!r}", "pass policy=module:Class", ("policy",))
    obj = getattr(module, name)
    policy = obj() if isinstance(obj, type) else obj
    if not callable(getattr(policy, "act", None)):
        raise SomgenError(None, f"{spec} has no act(observation) method", "see docs/agents.md for the protocol")
    return policy


def env_settings(policy) -> dict:
    """The environment settings a policy asks for (``action_mode`` defaults to ``low``)."""
    kwargs = dict(getattr(policy, "env_kwargs", None) or {})
    unknown = set(kwargs) - set(ENV_KEYS)
    if unknown:
        raise SomgenError(None, f"the policy's env_kwargs has unknown keys {sorted(unknown)}",
                          f"use only {', '.join(ENV_KEYS)}")
    kwargs.setdefault("action_mode", "low")
    return kwargs


def run_plugin_episode(policy_spec: str, episode: dict, som_path: str, variant_path: str, pose: str, steps: int,
                       seed, sensor: str = "range", scene_root=None,
                       depth: DepthOptions | None = None) -> tuple[dict, dict]:
    """Run one episode with a plug-in policy; returns ``(prediction, trajectory)`` like ``run_episode``.

    ``sensor``, ``scene_root`` and ``depth`` (``somgen agent``'s sensor options, the range included; None:
    :data:`~somgen.agent.depth.SOM_CAMERA`, as for :func:`~somgen.agent.depth.depth_sensor`) choose the
    environment's sensor as for the baselines."""
    from ..env import SpotTheDifferenceEnv

    policy = load_policy(policy_spec)
    from ..episodes.record import SOM_PATH, VARIANT_PATH

    ep = dict(episode, info={**episode["info"], SOM_PATH: str(Path(som_path).resolve()),
                             VARIANT_PATH: str(Path(variant_path).resolve())})
    env = SpotTheDifferenceEnv([ep], data_root=Path(som_path).parent, pose=pose, max_steps=steps, record=True, sensor=sensor, scene_root=scene_root,
                               **options_or_som_camera(depth).keywords(), **env_settings(policy))
    obs, info = env.reset(seed=int(seed.generate_state(1)[0]) if hasattr(seed, "generate_state") else int(seed))
    if callable(getattr(policy, "reset", None)):
        policy.reset(obs, info)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    return env.prediction(), env.trajectory()


class LearnedPolicy:
    """A stable-baselines3 PPO model written by ``somgen train`` (``RUN/model.zip`` beside ``RUN/config.json``)."""

    def __init__(self, path: str | Path) -> None:
        from ..learn.deps import require

        require()
        from stable_baselines3 import PPO

        path = Path(path)
        config_file = path.parent / "config.json"
        if not path.is_file() or not config_file.is_file():
            raise SomgenError(path, "no model.zip with its config.json", "pass learned:RUN/model.zip of 'somgen train'")
        config = json.loads(config_file.read_text())
        self.env_kwargs = {k: config["env"][k] for k in ENV_KEYS if k in config["env"]}
        self.model = PPO.load(str(path), device="cpu")

    def act(self, observation):
        action, _ = self.model.predict(observation, deterministic=True)
        return action
