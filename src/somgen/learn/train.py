"""``somgen train``: PPO (stable-baselines3) on :class:`somgen.env.SpotTheDifferenceEnv` with the paper's rewards.

Writes ``OUT/model.zip`` (the final model), ``OUT/config.json`` (environment and PPO settings, seed: what
``somgen agent --policy learned:OUT/model.zip`` rebuilds the environment from), ``OUT/checkpoints/``
(``model_<steps>_steps.zip`` every ``checkpoint_every`` steps) and ``OUT/logs/`` (``progress.csv`` and a
TensorBoard event file). Hyperparameters are the paper's (its supplementary table) where they fit: Adam
with lr 2.5e-4 and eps 1e-5, clip 0.2, entropy 1e-3, value loss 0.5, gamma 0.99, GAE tau 0.95, 4 epochs, 4
mini-batches, max grad norm 0.5, a rollout of 20 global steps per environment (20 x N low-level steps).
Runs on one torch thread, so that the same seed gives the same training curve.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .. import defaults as D
from ..agent.depth import DepthOptions
from ..errors import SomgenError
from .deps import require

PAPER_PPO: dict[str, Any] = {"learning_rate": 2.5e-4, "clip_range": 0.2, "ent_coef": 1e-3, "vf_coef": 0.5,
                             "gamma": 0.99, "gae_lambda": 0.95, "n_epochs": 4, "max_grad_norm": 0.5}
MINI_BATCHES = 4
ADAM_EPS = 1e-5


def small_cnn():
    """A features extractor for ``(C, G, G)`` maps of any G >= 8 (three stride-2 convolutions, a 4 x 4 max
    pool, a 256-unit layer: the paper's hidden size). Defined lazily so that torch loads only when training."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class SmallCNN(BaseFeaturesExtractor):
        def __init__(self, observation_space, features_dim: int = 256) -> None:
            super().__init__(observation_space, features_dim)
            n = observation_space.shape[0]
            nn = torch.nn
            self.net = nn.Sequential(
                nn.Conv2d(n, 32, 3, stride=2, padding=1), nn.ReLU(),
                nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
                nn.Conv2d(64, 64, 3, stride=2, padding=1), nn.ReLU(),
                nn.AdaptiveMaxPool2d(4), nn.Flatten(), nn.Linear(64 * 16, features_dim), nn.ReLU())

        def forward(self, observations):
            return self.net(observations)

    return SmallCNN


def train(episodes, out_dir, reward: str = "cr+dr", steps: int = 100_000, seed: int = 0, data_root=None,
          n_envs: int = 1, action_mode: str = "global", obs_size: int = 64, local_scale: int = 4,
          goal_every: int = 25, max_steps: int | None = None, pose: str = "oracle", sensor_range: float = D.SENSOR_RANGE,
          n_steps: int | None = None, checkpoint_every: int = 10_000, subprocess: bool = False,
          overwrite: bool = False, progress: bool = False, sensor: str = "range", scene_root=None,
          depth_noise: str = D.DEPTH_NOISE, depth_sigma: float | None = None,
          image_size: int | None = D.DEPTH_IMAGE_SIZE) -> Path:
    """Train a PPO agent and write it to ``out_dir`` (see the module docstring); returns ``out_dir``.

    ``steps`` counts environment steps (global goals in ``global`` mode); ``n_steps`` is the rollout per
    environment (default 20 global goals, or 20 x ``goal_every`` low-level actions). ``sensor`` (``range``
    or ``depth``), ``scene_root``, ``depth_noise``, ``depth_sigma`` and ``image_size`` choose the
    environments' sensor as ``somgen agent`` does; they are recorded in ``config.json``.
    """
    require()
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from ..env import SpotTheDifferenceEnv, reward_spec

    out = Path(out_dir)
    if (out / "model.zip").exists() and not overwrite:
        raise SomgenError(out, "already holds a trained model.zip", "use another `out_dir` folder or pass overwrite=True", ("out_dir", "overwrite"))
    if steps < 1 or n_envs < 1:
        raise SomgenError(None, f"steps ({steps}) and n_envs ({n_envs}) must be positive", "pass steps=1 or more", ("steps",))
    spec = reward_spec(reward)
    env_kwargs: dict[str, Any] = {"episodes": str(episodes), "data_root": None if data_root is None else str(data_root),
                  "reward": str(reward).lower(), "action_mode": action_mode, "obs_size": int(obs_size),
                  "local_scale": int(local_scale), "goal_every": int(goal_every), "max_steps": max_steps,
                  "pose": pose, "sensor": sensor, "scene_root": None if scene_root is None else str(scene_root),
                  **DepthOptions(depth_noise, depth_sigma, image_size, sensor_range).keywords()}
    SpotTheDifferenceEnv(**env_kwargs)  # bad settings fail here, in one line
    rollout = n_steps or (20 if action_mode == "global" else 20 * int(goal_every))
    ppo: dict[str, Any] = dict(PAPER_PPO, n_steps=int(rollout),
                               batch_size=max(int(rollout) * n_envs // MINI_BATCHES, 2))
    torch.set_num_threads(1)
    vec = make_vec_env(SpotTheDifferenceEnv, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                       vec_env_cls=SubprocVecEnv if subprocess and n_envs > 1 else DummyVecEnv)
    model = PPO("CnnPolicy", vec, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"features_extractor_class": small_cnn(), "optimizer_kwargs": {"eps": ADAM_EPS},
                               "normalize_images": True}, **ppo)
    out.mkdir(parents=True, exist_ok=True)
    model.set_logger(configure(str(out / "logs"), ["csv", "tensorboard"]))
    checkpoints = CheckpointCallback(max(checkpoint_every // n_envs, 1), str(out / "checkpoints"), name_prefix="model")
    model.learn(total_timesteps=int(steps), callback=checkpoints, progress_bar=False)
    model.save(str(out / "model.zip"))
    vec.close()
    config = {"env": env_kwargs, "reward": {"name": str(reward).lower(), "exploration": spec.exploration,
                                            "beta1": spec.beta1, "beta2": spec.beta2},
              "ppo": ppo, "adam_eps": ADAM_EPS, "seed": int(seed), "steps": int(steps), "n_envs": int(n_envs),
              "torch": torch.__version__}
    (out / "config.json").write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
    return out
