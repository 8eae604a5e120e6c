"""A user's own Gymnasium environment through the run machinery:
`dac_rs.train(config, run_dir, env=...)` with a registered Gymnasium id or
a factory, `dac_rs.resume` continuing it exactly at an episode boundary,
`dac_rs.sweep` over seeds, and each way an environment can be wrong as a
clear Python error that leaves the run directory resumable."""

import json

import gymnasium as gym
import numpy as np
import pytest

import dac_rs

CONFIG = {
    "algo": "sac",
    "threads": 1,
    "checkpoint_every": 100,
    "trainer": {"total_steps": 600, "initial_steps": 100, "eval_every": 300, "eval_episodes": 1},
    "sac": {"common": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 32}},
}

SAME = ["config.toml", "eval.csv", "episodes.csv", "metrics.jsonl", "agent.safetensors"]


class Drift(gym.Env):
    """A point pushed along a line: float64 observations (as Gymnasium's
    MuJoCo tasks give), reward -|x|, truncated after 40 steps. `fail_at`
    makes step number `fail_at` (counted over the instance's life) misbehave
    as `how` says."""

    def __init__(self, fail_at=None, how=None, obs_size=2):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_size,), np.float64)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.fail_at, self.how, self.steps, self.obs_size = fail_at, how, 0, obs_size
        self.actions = []

    def _obs(self):
        return np.array([self.x, self.t / 40.0] + [0.0] * (self.obs_size - 2), np.float64)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-1, 1)), 0
        return self._obs(), {}

    def step(self, action):
        self.steps += 1
        self.actions.append(np.array(action))
        self.x += 0.1 * float(action[0])
        self.t += 1
        obs, reward = self._obs(), -abs(self.x)
        if self.steps == self.fail_at:
            if self.how == "raise":
                raise RuntimeError("the simulator broke")
            if self.how == "nan":
                obs[1] = np.nan
            if self.how == "reward":
                reward = float("inf")
            if self.how == "shape":
                obs = obs[:1]
        return obs, reward, False, self.t >= 40, {}


def drift(seed):
    return Drift()


class StatefulDrift(Drift):
    """Drift with the opt-in state API: the runner may checkpoint it
    mid-episode."""

    def get_state(self):
        return {"x": self.x, "t": self.t, "rng": self.np_random.bit_generator.state}

    def set_state(self, state):
        self.x, self.t = state["x"], state["t"]
        self.np_random.bit_generator.state = state["rng"]


def stateful(seed):
    return StatefulDrift()


def test_a_gymnasium_id_trains_with_the_run_directory(tmp_path):
    seen = []
    summary = dac_rs.train(CONFIG, tmp_path / "run", env="Pendulum-v1", callback=seen.append, progress=False)
    assert summary["complete"] and summary["steps"] == 600
    assert [r["step"] for r in seen] == [300, 600]
    for name in SAME + ["summary.json"]:
        assert (tmp_path / "run" / name).exists(), name
    assert 'task = "gymnasium:Pendulum-v1"' in (tmp_path / "run" / "config.toml").read_text()
    # Pendulum-v1's 200-step episodes, from Gymnasium's own TimeLimit.
    episodes = (tmp_path / "run" / "episodes.csv").read_text().splitlines()
    assert len(episodes) == 1 + 3
    # The same run named by its task alone, without env=: the same bytes.
    dac_rs.train({**CONFIG, "task": "gymnasium:Pendulum-v1"}, tmp_path / "again", progress=False)
    for name in SAME:
        assert (tmp_path / "run" / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def test_a_factory_run_stopped_and_resumed_equals_the_run_straight_through(tmp_path):
    dac_rs.train(CONFIG, tmp_path / "straight", env=drift, progress=False)
    assert 'task = "drift"' in (tmp_path / "straight" / "config.toml").read_text()
    # The agent loads without its environment, and saves and loads again.
    agent = dac_rs.Agent.load(tmp_path / "straight")
    assert (agent.obs_dim, agent.action_dim, agent.algo) == (2, 1, "sac")
    agent.save(tmp_path / "copy.safetensors")
    assert dac_rs.Agent.load(tmp_path / "copy.safetensors").updates == agent.updates > 0

    def stop(record):
        raise ZeroDivisionError("stop here")

    # The callback's error at step 300 ends the run at the next episode
    # boundary (step 320), where a checkpoint is written.
    with pytest.raises(ZeroDivisionError, match="stop here"):
        dac_rs.train(CONFIG, tmp_path / "stopped", env=drift, callback=stop, progress=False)
    assert (tmp_path / "stopped" / "checkpoint.safetensors").exists()
    assert not (tmp_path / "stopped" / "agent.safetensors").exists()
    assert json.loads((tmp_path / "stopped" / "summary.json").read_text())["steps"] == 320
    with pytest.raises(ValueError, match=r"trains the environment \"drift\".*env="):
        dac_rs.resume(tmp_path / "stopped", progress=False)
    summary = dac_rs.resume(tmp_path / "stopped", env=drift, progress=False)
    assert summary["complete"] and summary["resumes"] == 1
    for name in SAME:
        assert (tmp_path / "straight" / name).read_bytes() == (tmp_path / "stopped" / name).read_bytes(), name


def test_an_env_with_get_state_is_checkpointed_mid_episode_and_resumed_exactly(tmp_path):
    dac_rs.train(CONFIG, tmp_path / "straight", env=stateful, progress=False)

    def stop(record):
        raise ZeroDivisionError("stop here")

    with pytest.raises(ZeroDivisionError):
        dac_rs.train(CONFIG, tmp_path / "stopped", env=stateful, callback=stop, progress=False)
    # Stopped at step 300 itself, mid-episode (episodes are 40 steps): the
    # plain Drift waits for the episode's end at 320.
    summary = json.loads((tmp_path / "stopped" / "summary.json").read_text())
    assert summary["steps"] == 300 and not summary["complete"]
    assert dac_rs.resume(tmp_path / "stopped", env=stateful, progress=False)["complete"]
    for name in SAME:
        assert (tmp_path / "straight" / name).read_bytes() == (tmp_path / "stopped" / name).read_bytes(), name


def test_each_episode_is_reset_with_its_own_seed_and_actions_stay_in_bounds(tmp_path):
    made = []

    def recording(seed):
        env = Drift()
        made.append((seed, env))
        original = env.reset

        def reset(seed=None, options=None):
            env.seeds = getattr(env, "seeds", []) + [seed]
            return original(seed=seed, options=options)

        env.reset = reset
        return env

    dac_rs.train(CONFIG, tmp_path / "run", env=recording, progress=False)
    (train_seed, train_env), (eval_seed, eval_env) = made
    assert (train_seed, eval_seed) == (0, 1)
    # 600 steps of 40-step episodes: 15 resets, each seeded, all different.
    assert len(train_env.seeds) == 15 and len(set(train_env.seeds)) == 15
    assert all(isinstance(s, int) for s in train_env.seeds)
    actions = np.concatenate(train_env.actions)
    assert actions.min() >= -2.0 and actions.max() <= 2.0 and actions.max() > 1.0


def test_a_sweep_over_seeds_of_a_users_env(tmp_path):
    out = dac_rs.sweep(CONFIG, tmp_path / "sweep", seeds=[0, 1], env=drift, progress=False)
    assert [(o["seed"], o["status"]) for o in out] == [(0, "done"), (1, "done")]
    assert str(out[0]["dir"]).endswith("sac/drift/seed0") and out[0]["summary"]["complete"]
    assert (tmp_path / "sweep" / "sac" / "drift" / "seed1" / "agent.safetensors").exists()
    again = dac_rs.sweep(CONFIG, tmp_path / "sweep", seeds=[0, 1], env=drift, progress=False)
    assert [o["status"] for o in again] == ["skipped", "skipped"]
    with pytest.raises(ValueError, match="seeds: empty"):
        dac_rs.sweep(CONFIG, tmp_path / "none", seeds=[], env=drift)


@pytest.mark.parametrize(
    "how, error, match",
    [
        ("raise", RuntimeError, "the simulator broke"),
        ("nan", ValueError, r"step returned an observation with NaN at entry 1"),
        ("reward", ValueError, r"step returned the reward inf; allowed: a finite number"),
        ("shape", ValueError, r"step returned an observation of shape \(1,\); its observation_space holds 2"),
    ],
)
def test_a_failing_env_raises_and_leaves_the_run_resumable(tmp_path, how, error, match):
    def broken(seed):
        return Drift(fail_at=250, how=how)

    with pytest.raises(error, match=match):
        dac_rs.train(CONFIG, tmp_path / "run", env=broken, progress=False)
    assert (tmp_path / "run" / "checkpoint.safetensors").exists()
    summary = dac_rs.resume(tmp_path / "run", env=drift, progress=False)
    assert summary["complete"] and summary["resumes"] == 1


def test_envs_it_cannot_train_on_are_refused_by_name(tmp_path):
    with pytest.raises(TypeError, match=r"action_space must be a gymnasium.spaces.Box, got Discrete\(2\)"):
        dac_rs.train(CONFIG, tmp_path / "a", env="CartPole-v1", progress=False)

    def dict_obs(seed):
        env = Drift()
        env.observation_space = gym.spaces.Dict({"x": gym.spaces.Box(-1, 1, (1,))})
        return env

    with pytest.raises(TypeError, match="observation_space must be a gymnasium.spaces.Box.*FlattenObservation"):
        dac_rs.train(CONFIG, tmp_path / "b", env=dict_obs, progress=False)

    def unbounded(seed):
        env = Drift()
        env.action_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        return env

    with pytest.raises(ValueError, match=r"action_space: entry 0 has bounds \[-inf, inf\]"):
        dac_rs.train(CONFIG, tmp_path / "c", env=unbounded, progress=False)
    with pytest.raises(ValueError, match=r"`task` = \"cheetah-run\" is a built-in task"):
        dac_rs.train({**CONFIG, "task": "cheetah-run"}, tmp_path / "d", env=drift, progress=False)
    with pytest.raises(ValueError, match=r"`task` = \"gymnasium:Pendulum-v1\" names a Gymnasium id, but env= gives \"Hopper-v5\""):
        dac_rs.train({**CONFIG, "task": "gymnasium:Pendulum-v1"}, tmp_path / "g", env="Hopper-v5", progress=False)
    with pytest.raises(ValueError, match="names a Gymnasium id, but env= gives a factory"):
        dac_rs.train({**CONFIG, "task": "gymnasium:Pendulum-v1"}, tmp_path / "h", env=drift, progress=False)
    with pytest.raises(TypeError, match=r"env: expected a registered Gymnasium id \(str\) or a factory"):
        dac_rs.train(CONFIG, tmp_path / "e", env=3, progress=False)
    with pytest.raises(gym.error.Error):
        dac_rs.train(CONFIG, tmp_path / "f", env="NoSuchEnv-v0", progress=False)


def test_a_gymnasium_mujoco_task_trains_by_its_id(tmp_path):
    # Hopper-v5 (gymnasium[mujoco]): float64 observations, and episodes that
    # end as terminal when the hopper falls.
    config = {**CONFIG, "trainer": {**CONFIG["trainer"], "total_steps": 400, "initial_steps": 300,
                                    "eval_every": 400}}
    summary = dac_rs.train(config, tmp_path / "hopper", env="Hopper-v5", progress=False)
    assert summary["complete"]
    assert gym.make("Hopper-v5").observation_space.dtype == np.float64
    agent = dac_rs.Agent.load(tmp_path / "hopper")
    assert (agent.obs_dim, agent.action_dim) == (11, 3)
    ends = [int(line.split(",")[0]) for line in (tmp_path / "hopper" / "episodes.csv").read_text().splitlines()[1:]]
    # Random actions topple the hopper within tens of steps: many episodes,
    # each far shorter than the 1000-step time limit.
    assert len(ends) > 5 and max(b - a for a, b in zip([0] + ends, ends)) < 1000
