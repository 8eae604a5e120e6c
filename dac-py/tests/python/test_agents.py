"""Agents from Python equal the Rust agents bit for bit, and agent files
move between `dac train`, `dac eval` and Python both ways."""

import pathlib
import subprocess

import numpy as np
import pytest

import dac_rs
from conftest import load_json

ALGOS = list(dac_rs.algorithms())


def _batch(record):
    b = record["batch"]
    return {k: np.array(v, dtype=np.float32) for k, v in b.items()}


def _shaped(record, agent):
    b = _batch(record)
    n = agent.batch_size
    for k in ("obs", "next_obs"):
        b[k] = b[k].reshape(n, agent.obs_dim)
    b["action"] = b["action"].reshape(n, agent.action_dim)
    return b


def test_every_algorithm_has_a_rust_reference(reference):
    have = {p.stem for p in (reference / "agents").glob("*.json")}
    assert have == set(ALGOS)


@pytest.mark.parametrize("algo", ALGOS)
def test_update_equals_rust_bit_for_bit(reference, algo, tmp_path):
    record = load_json(reference / "agents" / f"{algo}.json")
    agent = dac_rs.Agent(algo, record["obs_dim"], record["action_dim"], seed=record["seed"])
    batch = _shaped(record, agent)
    for want in record["metrics"]:
        got = agent.update(batch)
        assert got == want  # every float equal, None where Rust has None
    act = agent.act(batch["obs"][0])
    assert np.array_equal(act, np.array(record["act"], np.float32))
    # The saved file equals the one Rust saved, byte for byte.
    agent.save(tmp_path / "agent.safetensors")
    assert (tmp_path / "agent.safetensors").read_bytes() == pathlib.Path(record["file"]).read_bytes()


@pytest.mark.parametrize("algo", ALGOS)
def test_load_restores_exactly(reference, algo, tmp_path):
    record = load_json(reference / "agents" / f"{algo}.json")
    loaded = dac_rs.Agent.load(record["file"])
    assert (loaded.algo, loaded.obs_dim, loaded.action_dim, loaded.updates) == (
        algo,
        record["obs_dim"],
        record["action_dim"],
        len(record["metrics"]),
    )
    obs = _batch(record)["obs"][: loaded.obs_dim]
    assert np.array_equal(loaded.act(obs), np.array(record["act"], np.float32))
    loaded.save(tmp_path / "again.safetensors")
    assert (tmp_path / "again.safetensors").read_bytes() == pathlib.Path(record["file"]).read_bytes()


def test_every_preset_builds():
    for name, p in dac_rs.presets().items():
        agent = dac_rs.Agent(p["algo"], 5, 2, preset=name)
        assert agent.algo == p["algo"]
        assert f'preset = "{name}"' in agent.config


def test_config_dict_equals_toml_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[dac]\ninit_optimism = 1.5\n\n[dac.common]\nactor_hidden = [32, 32]\n')
    a = dac_rs.Agent("dac", 4, 1, config={"dac": {"init_optimism": 1.5, "common": {"actor_hidden": [32, 32]}}})
    b = dac_rs.Agent("dac", 4, 1, config=str(path))
    c = dac_rs.Agent("dac", 4, 1, config=path)
    assert a.config == b.config == c.config
    assert "init_optimism = 1.5" in a.config


def test_explore_and_act_take_one_or_many():
    agent = dac_rs.Agent("sac", 3, 2, config={"sac": {"common": {"actor_hidden": [8], "critic_hidden": [8]}}})
    one = np.zeros(3, np.float32)
    many = np.zeros((4, 3), np.float32)
    assert agent.explore(one).shape == (2,)
    assert agent.act(many).shape == (4, 2)
    a = agent.act(many)
    assert np.all(a == a[0])  # deterministic
    assert np.all(np.abs(agent.explore(many)) <= 1)


def _dac_train(dac_bin, run_dir):
    subprocess.run(
        [dac_bin, "train", "--task", "pendulum", "--algo", "sac", "--steps", "400",
         "--initial-steps", "200", "--eval-every", "400", "--eval-episodes", "1",
         "--hidden", "16", "--threads", "1", "--plain", "--run-dir", str(run_dir)],
        check=True, capture_output=True,
    )


def _dac_eval(dac_bin, target):
    out = subprocess.run(
        [dac_bin, "eval", str(target), "--episodes", "2", "--seed", "5"],
        check=True, capture_output=True, text=True,
    ).stdout
    return out.splitlines()


def test_dac_train_agent_loads_in_python_and_back(dac_bin, tmp_path):
    run = tmp_path / "run"
    _dac_train(dac_bin, run)
    # The run directory and its agent file both load.
    from_dir = dac_rs.Agent.load(run)
    from_file = dac_rs.Agent.load(run / "agent.safetensors")
    obs = np.random.default_rng(0).normal(size=(16, 3)).astype(np.float32)
    assert np.array_equal(from_dir.act(obs), from_file.act(obs))
    assert from_file.algo == "sac" and from_file.updates > 0
    # Saved from Python, `dac eval` reads it and gets the run's returns.
    from_file.save(tmp_path / "py.safetensors")
    assert _dac_eval(dac_bin, tmp_path / "py.safetensors") == _dac_eval(dac_bin, run)
    # And back: the Python file loads in Python with the same policy.
    again = dac_rs.Agent.load(tmp_path / "py.safetensors")
    assert np.array_equal(again.act(obs), from_dir.act(obs))


def test_python_agent_evaluates_with_dac_eval(dac_bin, tmp_path):
    agent = dac_rs.Agent("dac", 3, 1, task="pendulum", config={"dac": {"common": {"actor_hidden": [8], "critic_hidden": [8]}}})
    agent.save(tmp_path / "fresh.safetensors")
    lines = _dac_eval(dac_bin, tmp_path / "fresh.safetensors")
    assert lines and "mean return" in lines[-1]


def test_update_runs_at_the_configured_batch_size():
    agent = dac_rs.Agent("td3", 3, 1, config={"td3": {"common": {"batch_size": 8}}})
    assert agent.batch_size == 8
    batch = {
        "obs": np.zeros((8, 3), np.float32),
        "action": np.zeros((8, 1), np.float32),
        "reward": np.ones(8, np.float32),
        "next_obs": np.zeros((8, 3), np.float32),
        "mask": np.ones(8, np.float32),
    }
    m = agent.update(batch)
    assert set(m) >= {"critic_loss", "actor_loss", "q_mean"} and agent.updates == 1
