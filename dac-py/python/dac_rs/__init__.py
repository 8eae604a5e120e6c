"""dac-rs from Python: the DeepMind Control Suite tasks as Gymnasium
environments and every agent of dac-rs (DAC, SAC, TD3, RedQ, OAC, ND-TOP,
BRO and their presets) on numpy arrays, on the project's Rust core.

    import dac_rs
    env = dac_rs.make("cheetah-run", seed=0)
    agent = dac_rs.Agent("dac", env.observation_space.shape[0], env.action_space.shape[0])

docs/python.md is the guide.
"""

from __future__ import annotations

from ._core import Agent, __version__, algorithms as _algorithms, presets as _presets
from ._core import ReplayBuffer, resume, sweep, train
from .envs import DmcEnv, DmcVectorEnv, make, make_vec, tasks

__all__ = [
    "Agent",
    "DmcEnv",
    "DmcVectorEnv",
    "ReplayBuffer",
    "algorithms",
    "make",
    "make_vec",
    "presets",
    "resume",
    "sweep",
    "tasks",
    "train",
    "__version__",
]


def algorithms() -> dict[str, str]:
    """The algorithms, as ``{name: description}``."""
    return dict(_algorithms())


def presets() -> dict[str, dict[str, str]]:
    """The presets, as ``{name: {"algo": ..., "paper": ...}}``."""
    return {name: {"algo": algo, "paper": paper} for name, algo, paper in _presets()}
