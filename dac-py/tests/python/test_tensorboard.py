"""A run's TensorBoard event files (tensorboard/ of the run directory), read
with the real `tensorboard` package's reader: the tags, steps and values
against the run's CSV and JSONL logs, and a run killed past its checkpoint
then resumed with `dac resume`, whose orphaned events TensorBoard drops at
the new session's SessionLog START."""

import csv
import json
import signal
import subprocess
import sys

import numpy as np

import dac_rs
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

# A tiny DAC run on pendulum (200-step episodes): an evaluation every 400
# agent steps, a metrics line every 50 gradient steps, a checkpoint every 500.
CONFIG = {
    "task": "pendulum",
    "algo": "dac",
    "threads": 1,
    "metrics_every": 50,
    "checkpoint_every": 500,
    "trainer": {
        "total_steps": 1200,
        "initial_steps": 200,
        "replay_ratio": 1,
        "replay_capacity": 2000,
        "eval_every": 400,
        "eval_episodes": 1,
    },
    "dac": {"common": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16}},
}

# CleanRL's tags (sac_continuous_action.py) and the project's own.
TAGS = {
    "charts/episodic_return",
    "charts/episodic_length",
    "charts/SPS",
    "charts/train_seconds",
    "charts/updates",
    "eval/mean_return",
    "losses/qf_loss",
    "losses/qf1_values",
    "losses/q_spread",
    "losses/actor_loss",
    "losses/alpha",
    "losses/entropy",
    "optimism/beta_ub",
    "optimism/actor_loss",
    "optimism/tau",
    "optimism/kl",
}


def accumulate(path):
    acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
    acc.Reload()
    return acc


def series(acc, tag):
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def f32(x):
    return float(np.float32(x))


def rows(path):
    with open(path) as f:
        return [[float(x) for x in r] for r in list(csv.reader(f))[1:]]


def test_the_tensorboard_reader_sees_every_log_under_its_tag(tmp_path):
    run = tmp_path / "run"
    dac_rs.train(CONFIG, run, progress=False)
    files = sorted((run / "tensorboard").iterdir())
    assert len(files) == 1 and files[0].name.startswith("events.out.tfevents."), files
    acc = accumulate(run / "tensorboard")
    assert set(acc.Tags()["scalars"]) == TAGS

    episodes = rows(run / "episodes.csv")
    assert series(acc, "charts/episodic_return") == [(int(s), f32(r)) for s, r in episodes]
    assert series(acc, "charts/episodic_length") == [(int(s), 200.0) for s, _ in episodes]
    evals = rows(run / "eval.csv")
    assert [s for s, _ in series(acc, "eval/mean_return")] == [400, 800, 1200]
    assert series(acc, "eval/mean_return") == [(int(r[0]), f32(r[-1])) for r in evals]

    lines = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == 20
    for tag, key, div in [
        ("losses/qf_loss", "critic_loss", 2.0),  # per critic, as CleanRL's qf_loss
        ("losses/qf1_values", "q_mean", 1.0),
        ("losses/actor_loss", "actor_loss", 1.0),
        ("losses/alpha", "alpha", 1.0),
        ("optimism/beta_ub", "beta_ub", 1.0),
        ("optimism/tau", "tau", 1.0),
        ("optimism/kl", "kl", 1.0),
        ("charts/updates", "update", 1.0),
    ]:
        assert series(acc, tag) == [(l["step"], f32(l[key] / div)) for l in lines], tag
    sps = series(acc, "charts/SPS")
    assert [s for s, _ in sps] == [l["step"] for l in lines]
    assert all(v > 0 for _, v in sps)


def test_tensorboard_false_writes_no_event_file(tmp_path):
    dac_rs.train({**CONFIG, "tensorboard": False}, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "eval.csv").exists()
    assert not (tmp_path / "run" / "tensorboard").exists()


# A child process training until the evaluation of step 800, then killed
# (SIGKILL, as by a scheduler): its checkpoint is at step 500, so its event
# file holds orphaned events of steps 501-800.
CHILD = """
import json, os, signal, sys
import dac_rs
def callback(record):
    if record["step"] == 800:
        os.kill(os.getpid(), signal.SIGKILL)
dac_rs.train(json.loads(sys.argv[1]), sys.argv[2], callback=callback, progress=False)
"""


def test_a_resumed_run_shows_the_uninterrupted_series(tmp_path, dac_bin):
    whole = tmp_path / "whole"
    dac_rs.train(CONFIG, whole, progress=False)
    cut = tmp_path / "cut"
    child = subprocess.run([sys.executable, "-c", CHILD, json.dumps(CONFIG), str(cut)])
    assert child.returncode == -signal.SIGKILL
    (first,) = sorted((cut / "tensorboard").iterdir())
    orphaned = accumulate(first)
    assert [s for s, _ in series(orphaned, "eval/mean_return")] == [400, 800]

    subprocess.run([dac_bin, "resume", str(cut), "--plain"], check=True, capture_output=True)
    files = sorted((cut / "tensorboard").iterdir())
    assert len(files) == 2 and files[0] == first
    a, b = accumulate(whole / "tensorboard"), accumulate(cut / "tensorboard")
    assert set(b.Tags()["scalars"]) == TAGS
    for tag in TAGS - {"charts/SPS", "charts/train_seconds"}:
        # Each step once: the orphans of steps 501-800 were dropped.
        assert series(b, tag) == series(a, tag), tag
    assert [s for s, _ in series(b, "charts/episodic_return")] == [200, 400, 600, 800, 1000, 1200]
    seconds = [v for _, v in series(b, "charts/train_seconds")]
    assert seconds == sorted(seconds), "summed over the sessions"
