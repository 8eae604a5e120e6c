"""Gymnasium environments over the native tasks (dac_rs._core.RawEnv and
RawVecEnv): the spaces, seeding, time limit and autoreset as Gymnasium
defines them; the physics and rewards are dac-env's, stepped in Rust."""

from __future__ import annotations

import os
import secrets
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core


def _task_name(task: str, variants: dict[str, Any]) -> str:
    """``task`` with ``reward_scale=10`` style keyword variants appended as
    ``task@reward_scale=10`` (the CLI's spelling)."""
    if not variants:
        return task
    joined = ",".join(f"{k}={v}" for k, v in variants.items())
    return f"{task},{joined}" if "@" in task else f"{task}@{joined}"


def _random_seed() -> int:
    return secrets.randbits(63)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _episode_length(task: str, action_repeat: int) -> int:
    """Agent steps of an episode of ``task`` at ``action_repeat``: its time
    limit in control steps, divided (rounded up) by the repeat."""
    steps = _core.episode_steps(task.split("@")[0])
    return -(-steps // int(action_repeat))


def tasks() -> list[dict[str, Any]]:
    """Every task ``dac tasks`` lists, with its sizes:
    ``[{"name", "obs_dim", "action_dim", "sets"}, ...]``."""
    return [
        {"name": n, "obs_dim": o, "action_dim": a, "sets": list(s)}
        for n, o, a, s in _core.tasks()
    ]


_Obs = npt.NDArray[np.float32]


class DmcEnv(gym.Env[npt.NDArray[Any], npt.NDArray[Any]]):
    """One task as a ``gymnasium.Env``: float32 observations (unbounded
    Box), float32 actions in the task's bounds, the 1000-control-step time
    limit as ``truncated`` (1000 / action_repeat agent steps), and
    ``render()`` through MuJoCo's headless renderer."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        task: str,
        seed: Optional[int] = None,
        action_repeat: int = 1,
        render_mode: Optional[str] = None,
        width: int = 320,
        height: int = 240,
        camera: Optional[str] = None,
        **variants: Any,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r}; allowed: None, 'rgb_array'")
        self.task = _task_name(task, variants)
        self.seed_ = _random_seed() if seed is None else int(seed)
        self._raw = _core.RawEnv(self.task, self.seed_, int(action_repeat))
        self.action_repeat = int(action_repeat)
        self.observation_space: spaces.Box = spaces.Box(
            -np.inf, np.inf, shape=(self._raw.obs_dim,), dtype=np.float32
        )
        self.action_space: spaces.Box = spaces.Box(
            self._raw.action_low, self._raw.action_high, dtype=np.float32
        )
        if not self._raw.is_mujoco:
            # No model to draw (pendulum): no render modes.
            self.metadata = {**self.metadata, "render_modes": []}
            if render_mode is not None:
                raise ValueError(
                    f"render_mode: {self.task} is not a MuJoCo task and has nothing to "
                    "draw; allowed: None"
                )
        # One `step` is `action_repeat` control steps of the task.
        self.metadata = {
            **self.metadata,
            "render_fps": 1.0 / (self._raw.control_timestep * self.action_repeat),
        }
        self.render_mode = render_mode
        self._size = (int(width), int(height))
        self._camera = camera
        self._renderer: Optional[_core.RawRenderer] = None
        self.spec = EnvSpec(
            id=f"dac_rs/{task.split('@')[0]}-v0",
            entry_point="dac_rs.envs:DmcEnv",
            vector_entry_point="dac_rs.envs:DmcVectorEnv",
            max_episode_steps=_episode_length(self.task, self.action_repeat),
            kwargs=dict(task=task, seed=seed, action_repeat=action_repeat, **variants),
            disable_env_checker=True,
            order_enforce=False,
        )

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[_Obs, dict[str, Any]]:
        """Starts an episode; ``seed`` reseeds the initial-state generator
        (the same seed gives the same episode). Returns ``(obs, {})``."""
        super().reset(seed=seed)
        return self._raw.reset(None if seed is None else int(seed)), {}

    def step(self, action: Any) -> tuple[_Obs, float, bool, bool, dict[str, Any]]:
        """One agent step (``action_repeat`` control steps): ``(obs, reward,
        terminated, truncated, {})``; a float64 action is converted."""
        action = np.asarray(action, dtype=np.float32)
        obs, reward, terminated, truncated = self._raw.step(action)
        return obs, reward, terminated, truncated, {}

    def render(self) -> Optional[npt.NDArray[np.uint8]]:
        """The current frame, ``(height, width, 3)`` uint8, with
        ``render_mode="rgb_array"``; ``None`` otherwise."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = _core.RawRenderer(self._raw, *self._size)
        return self._renderer.render(self._raw, self._camera)

    def close(self) -> None:
        """Frees the renderer."""
        self._renderer = None

    # The state API, for testing the task against dm_control.

    def physics_state(self) -> dict[str, Any]:
        """time, qpos, qvel, act, ctrl, qacc_warmstart and the task's
        per-episode model edits (``{"site_pos": {"target": ...}}``)."""
        return self._raw.physics_state()

    def set_physics_state(self, state: dict[str, Any]) -> None:
        """Puts the task into ``state`` (as ``physics_state`` returns, e.g.
        read from dm_control's ``physics.data`` and ``physics.named.model``)."""
        self._raw.set_physics_state(state)

    def observation_keys(self) -> list[tuple[str, int, int]]:
        """dm_control's observation keys with their slices of the flat observation."""
        return self._raw.observation_keys()

    def observe_f64(self) -> np.ndarray:
        """The current observation, exactly (float64)."""
        return self._raw.observe_f64()

    def current_reward(self) -> float:
        """The task's reward for the current physics state."""
        return self._raw.reward()

    def step_count(self) -> int:
        """Control steps of the current episode."""
        return self._raw.step_count()

    def set_step_count(self, steps: int) -> None:
        """Sets the control steps of the current episode."""
        self._raw.set_step_count(int(steps))


_MODES = {
    "next_step": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
    "disabled": AutoresetMode.DISABLED,
}


class DmcVectorEnv(VectorEnv):
    """``num_envs`` copies of a task as a ``gymnasium.vector.VectorEnv``,
    stepped by Rust threads with the GIL released into arrays allocated
    once. Environment ``i`` equals ``make(task, seed + i)``, step for step;
    ``reset(seed=s)`` reseeds it with ``s + i``, as Gymnasium's vector
    environments do. Autoreset as Gymnasium defines it (default
    ``NEXT_STEP``). ``copy=False`` returns the internal arrays themselves
    (overwritten by the next step) instead of copies."""

    def __init__(
        self,
        task: str,
        num_envs: int,
        seed: Optional[int] = None,
        threads: Optional[int] = None,
        action_repeat: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        max_episode_steps: Optional[int] = None,
        **variants: Any,
    ):
        mode = (
            autoreset_mode
            if isinstance(autoreset_mode, AutoresetMode)
            else _MODES.get(autoreset_mode)
        )
        if mode is None:
            raise ValueError(
                f"autoreset_mode: {autoreset_mode!r}; allowed: a gymnasium.vector.AutoresetMode "
                "or one of 'next_step', 'same_step', 'disabled'"
            )
        self.task = _task_name(task, variants)
        length = _episode_length(self.task, action_repeat)
        if max_episode_steps is not None and int(max_episode_steps) < length:
            # gymnasium.make_vec passes the registered limit (the episode at
            # action repeat 1), which the task's own time limit reaches first.
            raise ValueError(
                f"max_episode_steps: {max_episode_steps} is below the task's own episode of "
                f"{length} steps at action_repeat {action_repeat}, which the vector env cannot "
                f"cut short; allowed: None or at least {length}"
            )
        self.seed_ = _random_seed() if seed is None else int(seed)
        auto = threads is None
        pool = max(1, min(int(num_envs), _cores())) if threads is None else int(threads)
        self._raw = _core.RawVecEnv(
            self.task, int(num_envs), self.seed_, int(action_repeat), pool, mode.value, auto
        )
        probe = _core.RawEnv(self.task, self.seed_, int(action_repeat))
        self.num_envs = int(num_envs)
        self.threads = self._raw.threads
        self.metadata = {
            "autoreset_mode": mode,
            "render_modes": [],
            "render_fps": 1.0 / (probe.control_timestep * int(action_repeat)),
        }
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, shape=(self._raw.obs_dim,), dtype=np.float32
        )
        self.single_action_space = spaces.Box(
            probe.action_low, probe.action_high, dtype=np.float32
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._mode = mode
        self._copy = bool(copy)

    def _out(self, a: npt.NDArray[Any]) -> npt.NDArray[Any]:
        return a.copy() if self._copy else a

    @property
    def stepping(self) -> str:
        """How steps run: ``"serial"`` (on the calling thread),
        ``"parallel"`` (the Rust threads), or ``"probing"`` while automatic
        threads (``threads=None``) time both ways over the first steps."""
        return self._raw.stepping

    def _seeds(self, seed: Union[int, list[Optional[int]], None]) -> Optional[list[Optional[int]]]:
        """Gymnasium's seed rule: ``None``; an int ``s`` (environment ``i``
        gets ``s + i``); or one seed (or ``None``) per environment."""
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(
                    f"seed: a list of {len(seed)} seeds for {self.num_envs} environments; "
                    "allowed: one per environment"
                )
            for s in seed:
                if s is not None and not isinstance(s, (int, np.integer)):
                    raise TypeError(f"seed: list entries must be int or None, got {type(s).__name__}")
            return [None if s is None else int(s) for s in seed]
        raise TypeError(
            f"seed: expected an int, a list of ints (one per environment) or None, got {type(seed).__name__}"
        )

    def reset(
        self,
        *,
        seed: Union[int, list[Optional[int]], None] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[_Obs, dict[str, Any]]:
        """Resets every environment (or those of ``options["reset_mask"]``),
        reseeded by Gymnasium's rule (``seed + i``, or one seed per
        environment). Returns ``(obs, {})``."""
        seeds = self._seeds(seed)
        mask = None
        if options and "reset_mask" in options:
            mask = np.ascontiguousarray(options["reset_mask"], dtype=np.bool_)
        obs = self._raw.reset(seeds, mask)
        return self._out(obs), {}

    def step(
        self, actions: Any
    ) -> tuple[_Obs, npt.NDArray[np.float64], npt.NDArray[np.bool_],
               npt.NDArray[np.bool_], dict[str, Any]]:
        """Steps every environment with its row of ``actions``:
        ``(obs, rewards, terminated, truncated, infos)``, autoreset as the
        env's ``autoreset_mode`` says."""
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        obs, rewards, terminated, truncated, final_obs, final_mask = self._raw.step(actions)
        infos: dict[str, Any] = {}
        if self._mode == AutoresetMode.SAME_STEP and final_mask.any():
            objs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(final_mask):
                objs[i] = final_obs[i].copy()
            infos["final_obs"] = objs
            infos["_final_obs"] = final_mask.copy()
            infos["final_info"] = {}
            infos["_final_info"] = final_mask.copy()
        return (
            self._out(obs),
            self._out(rewards),
            self._out(terminated),
            self._out(truncated),
            infos,
        )


def make(
    task: str, seed: Optional[int] = None, action_repeat: int = 1, **kwargs: Any
) -> DmcEnv:
    """A task of ``dac_rs.tasks()`` as a ``gymnasium.Env``. Keyword
    variants (``reward_scale=10``, ``reward_noise=0.5``) or the CLI's
    ``"cheetah-run@reward_scale=10"``; ``render_mode="rgb_array"``,
    ``width``, ``height``, ``camera`` for ``render()``.

    ``action_repeat`` defaults to 1: one ``step`` is one environment
    (control) step. ``dac train`` runs DAC and its baselines on DMC tasks at
    action repeat 2 (BRO at 1); pass ``action_repeat=2`` to step a task as
    they do."""
    return DmcEnv(task, seed=seed, action_repeat=action_repeat, **kwargs)


def make_vec(
    task: str,
    num_envs: int,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    **kwargs: Any,
) -> DmcVectorEnv:
    """``num_envs`` copies of a task as a ``gymnasium.vector.VectorEnv``,
    stepped in ``threads`` Rust threads; by default (``None``) up to one per
    env and at most the cores this process may use, used only where the
    first steps measure them faster than stepping on the calling thread."""
    return DmcVectorEnv(task, num_envs, seed=seed, threads=threads, **kwargs)


# Every task under ``dac_rs/TASK-v0``: ``gymnasium.make`` builds a DmcEnv
# and ``gymnasium.make_vec`` a DmcVectorEnv (``vector_entry_point``). The
# registered ``max_episode_steps`` is the episode at action repeat 1; at
# ``action_repeat=k`` the task's own time limit ends it after 1000 / k.
for _t in _core.tasks():
    _id = f"dac_rs/{_t[0]}-v0"
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="dac_rs.envs:DmcEnv",
            vector_entry_point="dac_rs.envs:DmcVectorEnv",
            max_episode_steps=_core.episode_steps(_t[0]),
            kwargs={"task": _t[0]},
        )
