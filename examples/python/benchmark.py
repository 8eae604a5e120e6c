"""How fast dac_rs is from Python, and what the Python boundary costs.

Prints, for pendulum (a step of about a microsecond, so the boundary
shows), cheetah-run and humanoid-walk: environment steps per second from
Python (one env through the Gymnasium API), the same stepping inside Rust,
dm_control's where it is installed, and the cost of the boundary per step;
then 8 envs at once: a Python loop over 8 single envs, make_vec(8) with
automatic threads (and the way it chose), on one thread and on every core,
and Gymnasium's AsyncVectorEnv over 8 dm_control envs (through shimmy,
where installed); and Agent.update from Python against the same update
timed inside Rust. Each pair is measured interleaved, `--rounds`
times, and the median is reported. docs/results.md records the figures.

    python examples/python/benchmark.py [--quick]
"""

import argparse
import statistics
import sys
import time
from typing import Any, Optional

import numpy as np

import dac_rs
from dac_rs import _core

Actions = np.ndarray[Any, np.dtype[np.float32]]


def python_env_seconds(task: str, steps: int, actions: Actions) -> float:
    env = dac_rs.make(task, seed=0)
    env.reset()
    start = time.perf_counter()
    for t in range(steps):
        _, _, terminated, truncated, _ = env.step(actions[t % len(actions)])
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start


def vec_env_seconds(
    task: str, steps: int, actions: Actions, n: int, threads: Optional[int] = None
) -> tuple[float, int, str]:
    venv = dac_rs.make_vec(task, n, seed=0, threads=threads)
    venv.reset(seed=0)
    batch = np.ascontiguousarray(np.repeat(actions[:, None, :], n, axis=1))
    for t in range(40):  # warm the pool up; automatic threads choose in the first 32
        venv.step(batch[t])
    start = time.perf_counter()
    for t in range(steps):
        venv.step(batch[t % len(batch)])
    return time.perf_counter() - start, venv.threads, venv.stepping


def singles_seconds(task: str, steps: int, actions: Actions, n: int) -> float:
    """A Python loop over `n` single envs: what a vector env must beat."""
    envs = [dac_rs.make(task, seed=i) for i in range(n)]
    for e in envs:
        e.reset()
    start = time.perf_counter()
    for t in range(steps):
        a = actions[t % len(actions)]
        for e in envs:
            _, _, terminated, truncated, _ = e.step(a)
            if terminated or truncated:
                e.reset()
    return time.perf_counter() - start


def async_dm_control_seconds(task: str, steps: int, actions: Actions, n: int) -> Optional[float]:
    """Gymnasium's AsyncVectorEnv (one process per env) over dm_control's
    task through shimmy, or None where either is not installed."""
    try:
        import gymnasium as gym
        import shimmy  # type: ignore[import-not-found]  # noqa: F401  (registers dm_control/...)
    except ImportError:
        return None
    from gymnasium.wrappers import FlattenObservation

    domain, name = task.split("-")
    venv = gym.vector.AsyncVectorEnv(
        [lambda: FlattenObservation(gym.make(f"dm_control/{domain}-{name}-v0")) for _ in range(n)]
    )
    venv.reset(seed=0)
    batch = np.repeat(actions[:, None, :], n, axis=1).astype(np.float64)
    start = time.perf_counter()
    for t in range(steps):
        venv.step(batch[t % len(batch)])
    seconds = time.perf_counter() - start
    venv.close()
    return seconds


def dm_control_seconds(task: str, steps: int, actions: Actions) -> Optional[float]:
    try:
        from dm_control import suite  # type: ignore[import-not-found]
    except ImportError:
        return None
    domain, name = task.split("-")
    env = suite.load(domain, name, task_kwargs={"random": 0})
    env.reset()
    start = time.perf_counter()
    for t in range(steps):
        if env.step(actions[t % len(actions)]).last():
            env.reset()
    return time.perf_counter() - start


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a short run (a smoke test, not a figure)")
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    # The hooks exist only in a package built with them (dac-py's
    # `test-hooks` feature).
    bench_env = getattr(_core, "_bench_env_seconds", None)
    bench_update = getattr(_core, "_bench_update_seconds", None)
    if bench_env is None or bench_update is None:
        sys.exit(
            "benchmark.py times the same work inside Rust through the package's test hooks; "
            "build it with them: ./scripts/python-setup.sh --test-hooks"
        )
    steps = 500 if args.quick else 5000
    rounds = 1 if args.quick else args.rounds
    updates = 5 if args.quick else 200

    print(f"dac_rs {dac_rs.__version__}; {rounds} rounds, medians")
    for task in ["pendulum", "cheetah-run", "humanoid-walk"]:
        info = {t["name"]: t for t in dac_rs.tasks()}[task]
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, size=(997, info["action_dim"])).astype(np.float32)
        py: list[float] = []
        rust: list[float] = []
        singles: list[float] = []
        auto: list[float] = []
        vec1: list[float] = []
        vecn: list[float] = []
        dm_async: list[float] = []
        chosen: list[str] = []
        vec_steps = max(steps // 8, 21)
        for _ in range(rounds):  # interleaved
            py.append(python_env_seconds(task, steps, actions))
            rust.append(bench_env(task, steps, actions.ravel().tolist(), 0))
            singles.append(singles_seconds(task, vec_steps, actions, 8))
            seconds, _, way = vec_env_seconds(task, vec_steps, actions, 8)
            auto.append(seconds)
            chosen.append(way)
            vec1.append(vec_env_seconds(task, vec_steps, actions, 8, threads=1)[0])
            seconds, threads, _ = vec_env_seconds(task, vec_steps, actions, 8, threads=_cores())
            vecn.append(seconds)
            if task != "pendulum":
                dm = async_dm_control_seconds(task, vec_steps, actions, 8)
                if dm is not None:
                    dm_async.append(dm)
        py_us = statistics.median(py) / steps * 1e6
        rust_us = statistics.median(rust) / steps * 1e6
        line = (
            f"{task:>14}: Python {1e6 / py_us:8.0f} steps/s ({py_us:6.1f} us)  "
            f"Rust {1e6 / rust_us:8.0f} steps/s ({rust_us:6.1f} us)  "
            f"boundary {py_us - rust_us:5.2f} us/step ({(py_us - rust_us) / rust_us:6.1%})"
        )
        dm = dm_control_seconds(task, steps, actions) if task != "pendulum" else None
        if task != "pendulum":
            line += f"  dm_control {steps / dm:7.0f} steps/s" if dm else "  dm_control not installed"
        print(line, flush=True)

        def rate(xs: list[float]) -> float:
            return 8 * vec_steps / statistics.median(xs)

        line = (
            f"{'8 envs':>14}: loop of singles {rate(singles):8.0f} steps/s  "
            f"make_vec(8) {rate(auto):8.0f} ({', '.join(sorted(set(chosen)))}), {rate(vec1):8.0f} on 1 thread, "
            f"{rate(vecn):8.0f} on {threads}"
        )
        if task != "pendulum":
            line += (
                f"  AsyncVectorEnv(8) of dm_control {rate(dm_async):7.0f} steps/s"
                if dm_async else "  AsyncVectorEnv of dm_control: shimmy not installed"
            )
        print(line, flush=True)

    for algo, obs_dim, action_dim in [("dac", 17, 6), ("sac", 17, 6)]:
        agent = dac_rs.Agent(algo, obs_dim, action_dim, seed=0)
        n = agent.batch_size
        batch = {
            "obs": np.zeros((n, obs_dim), np.float32),
            "action": np.zeros((n, action_dim), np.float32),
            "reward": np.ones(n, np.float32),
            "next_obs": np.zeros((n, obs_dim), np.float32),
            "mask": np.ones(n, np.float32),
        }
        agent.update(batch)
        py, rust = [], []
        for _ in range(rounds):  # interleaved
            start = time.perf_counter()
            for _ in range(updates):
                agent.update(batch)
            py.append(time.perf_counter() - start)
            rust.append(bench_update(algo, obs_dim, action_dim, updates))
        py_ms = statistics.median(py) / updates * 1e3
        rust_ms = statistics.median(rust) / updates * 1e3
        print(
            f"{algo:>4} update (cheetah-run sizes, batch {n}): Python {py_ms:6.2f} ms  "
            f"Rust {rust_ms:6.2f} ms  Python/Rust {py_ms / rust_ms:5.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
