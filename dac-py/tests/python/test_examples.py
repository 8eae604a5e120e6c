"""examples/python: the plain-Python training loop learns, and the
benchmark runs (in its --quick form; its figures are in docs/results.md)."""

import pathlib
import runpy
import subprocess
import sys

import numpy as np

import dac_rs

ROOT = pathlib.Path(__file__).resolve().parents[3]
EXAMPLES = ROOT / "examples" / "python"


def _loop():
    return runpy.run_path(str(EXAMPLES / "sac_pendulum.py"), run_name="sac_pendulum")


def _random_return(task, action_repeat, episodes, seed):
    env = dac_rs.make(task, seed=seed, action_repeat=action_repeat)
    rng = np.random.default_rng(seed)
    total = 0.0
    for _ in range(episodes):
        env.reset()
        done = False
        while not done:
            a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            _, r, te, tr, _ = env.step(a)
            total += r
            done = te or tr
    return total / episodes


def test_sac_loop_learns_pendulum_swingup():
    # The loop of the example, at a budget CI affords (LEARN_ARGS); the
    # policy it learns swings the pole up and holds it, far above what
    # random actions score.
    args = LEARN_ARGS
    final = _loop()["main"](args)
    baseline = _random_return("pendulum-swingup", 4, 3, seed=1)
    assert final > LEARN_THRESHOLD > baseline, (final, baseline)


def test_benchmark_runs():
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "benchmark.py"), "--quick"],
        check=True, capture_output=True, text=True,
    ).stdout
    assert "cheetah-run" in out and "humanoid-walk" in out and "Python/Rust" in out
