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


# The budget of the learning test: the swing-up of `pendulum` (Gym's
# Pendulum, in Rust: dense reward, 200-step episodes), which SAC solves in
# 10,000 steps as tests/learning.rs shows for the Rust trainer. DMC's
# pendulum-swingup has a sparse reward and takes far more steps than a CI
# run affords (docs/results.md has a longer run of this script on it).
LEARN_ARGS = [
    "--task", "pendulum", "--action-repeat", "1", "--steps", "10000",
    "--initial-steps", "1000", "--eval-every", "1000", "--eval-episodes", "5",
    "--hidden", "64",
]
# Gym's "solved" is -200; random actions score about -1200.
LEARN_THRESHOLD = -300.0


def test_sac_loop_learns_the_pendulum_swing_up():
    evals = _loop()["main"](LEARN_ARGS)
    baseline = _random_return("pendulum", 1, 5, seed=1)
    assert max(evals) > LEARN_THRESHOLD > baseline + 500, (evals, baseline)
    assert evals[0] < LEARN_THRESHOLD  # it learned: the first evaluation did not pass


def test_benchmark_runs():
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "benchmark.py"), "--quick"],
        check=True, capture_output=True, text=True,
    ).stdout
    assert "cheetah-run" in out and "humanoid-walk" in out and "Python/Rust" in out
