"""The environments: Gymnasium's checker on every task, trajectories equal
to dac-env's in Rust, the vector env equal to single envs, the state API."""

import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dac_rs
from conftest import load_json

TASKS = [t["name"] for t in dac_rs.tasks()]


def test_tasks_lists_every_task_with_sizes():
    tasks = {t["name"]: t for t in dac_rs.tasks()}
    assert len(tasks) == 30  # pendulum and the 29 DMC tasks
    assert (tasks["cheetah-run"]["obs_dim"], tasks["cheetah-run"]["action_dim"]) == (17, 6)
    assert (tasks["humanoid-walk"]["obs_dim"], tasks["humanoid-walk"]["action_dim"]) == (67, 21)
    assert "Table 2" in tasks["cheetah-run"]["sets"]


@pytest.mark.parametrize("task", TASKS + ["cheetah-run@reward_scale=10"])
def test_check_env_passes(task):
    env = dac_rs.make(task, seed=0, action_repeat=2)
    # The render modes are checked on a few tasks (test_render); here the
    # spaces, seeding, determinism and step API of every task.
    check_env(env, skip_render_check=True)
    assert isinstance(env, gym.Env)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.dtype == np.float32


def test_check_env_with_rendering():
    env = dac_rs.make("cartpole-swingup", seed=0, render_mode="rgb_array", width=64, height=48)
    check_env(env)


def test_registered_with_gymnasium():
    env = gym.make("dac_rs/walker-walk-v0", seed=1)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (24,)


def test_keyword_variants_equal_the_cli_spelling():
    a = dac_rs.make("cheetah-run", seed=4, reward_scale=10)
    b = dac_rs.make("cheetah-run@reward_scale=10", seed=4)
    plain = dac_rs.make("cheetah-run", seed=4)
    for e in (a, b, plain):
        e.reset()
    act = np.full(6, 0.3, np.float32)
    ra, rb, rp = (e.step(act)[1] for e in (a, b, plain))
    assert ra == rb == 10 * rp and rp != 0


def _trajectory(record):
    env = dac_rs.make(record["task"], seed=record["seed"], action_repeat=record["action_repeat"])
    obs, _ = env.reset()
    rows, rewards, terms, truncs = [obs], [], [], []
    for a in record["actions"]:
        obs, r, te, tr, _ = env.step(np.array(a, np.float32))
        if te or tr:
            rows.append(obs)
            obs, _ = env.reset()
        rows.append(obs)
        rewards.append(r)
        terms.append(te)
        truncs.append(tr)
    return rows, rewards, terms, truncs


def _env_records(reference):
    return sorted((reference / "envs").glob("env-*.json"))


def test_every_task_has_a_rust_trajectory(reference):
    names = {load_json(p)["task"] for p in _env_records(reference)}
    assert set(TASKS) <= names and "cheetah-run@reward_scale=10" in names


def test_trajectories_equal_rust(reference):
    for path in _env_records(reference):
        record = load_json(path)
        rows, rewards, terms, truncs = _trajectory(record)
        want = np.array(record["obs"], dtype=np.float32)
        got = np.stack(rows)
        assert got.shape == want.shape, record["task"]
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), record["task"]
        assert rewards == record["reward"], record["task"]
        assert terms == record["terminated"], record["task"]
        assert truncs == record["truncated"], record["task"]
        if record["task"] != "pendulum":
            # The DMC time limit: 1000 control steps = 500 agent steps here.
            assert truncs.index(True) == 499, record["task"]


def _single_env_run(task, n, seed, actions, mode):
    envs = [dac_rs.make(task, seed=seed + i, action_repeat=4) for i in range(n)]
    obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    done = [False] * n
    out = []
    for a in actions:
        rows, rews, tes, trs, finals = [], [], [], [], []
        for i, e in enumerate(envs):
            if mode == "next_step" and done[i]:
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
                done[i] = False
                final = None
            else:
                o, r, te, tr, _ = e.step(a[i])
                final = None
                if te or tr:
                    if mode == "next_step":
                        done[i] = True
                    else:
                        final = o
                        o, _ = e.reset()
            rows.append(o)
            rews.append(r)
            tes.append(te)
            trs.append(tr)
            finals.append(final)
        out.append((np.stack(rows), np.array(rews), np.array(tes), np.array(trs), finals))
    return obs, out


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("threads", [1, 2])
def test_make_vec_equals_single_envs(mode, threads):
    n, task, seed = 3, "cartpole-swingup", 11
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(1010, n, 1)).astype(np.float32)
    first, expected = _single_env_run(task, n, seed, actions, mode)
    threads = min(threads, len(os.sched_getaffinity(0)))
    venv = dac_rs.make_vec(
        task, n, seed=seed, threads=threads, autoreset_mode=mode, action_repeat=4
    )
    assert isinstance(venv, gym.vector.VectorEnv)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode(
        {"next_step": "NextStep", "same_step": "SameStep"}[mode]
    )
    assert venv.threads == threads
    obs, _ = venv.reset(seed=seed)
    assert np.array_equal(obs, first)
    ended = 0
    for a, (o, r, te, tr, finals) in zip(actions, expected):
        got = venv.step(a)
        assert np.array_equal(got[0], o)
        assert np.array_equal(got[1], r)
        assert np.array_equal(got[2], te) and np.array_equal(got[3], tr)
        if mode == "same_step":
            for i, f in enumerate(finals):
                if f is not None:
                    ended += 1
                    assert got[4]["_final_obs"][i]
                    assert np.array_equal(got[4]["final_obs"][i], f)
        else:
            ended += int(tr.sum())
    assert ended == n * 4  # four time limits of 250 agent steps each in 1010 steps


def test_make_vec_copies_unless_told_not_to():
    venv = dac_rs.make_vec("cartpole-balance", 2, seed=0)
    a, _ = venv.reset(seed=0)
    b = venv.step(np.zeros((2, 1), np.float32))[0]
    assert a is not b and not np.array_equal(a, b)
    shared = dac_rs.make_vec("cartpole-balance", 2, seed=0, copy=False)
    x, _ = shared.reset(seed=0)
    y = shared.step(np.zeros((2, 1), np.float32))[0]
    assert x is y


def test_vector_reset_mask_resets_only_the_chosen():
    venv = dac_rs.make_vec("cartpole-balance", 2, seed=0, autoreset_mode="disabled")
    first, _ = venv.reset(seed=0)
    stepped = venv.step(np.ones((2, 1), np.float32))[0]
    after, _ = venv.reset(options={"reset_mask": np.array([True, False])})
    assert np.array_equal(after[1], stepped[1])
    assert not np.array_equal(after[0], stepped[0])


@pytest.mark.parametrize("task", ["finger-turn_hard", "cheetah-run", "reacher-easy", "fish-swim"])
def test_physics_state_moves_an_episode_between_envs(task):
    src = dac_rs.make(task, seed=1)
    dst = dac_rs.make(task, seed=2)
    src.reset()
    dst.reset()
    rng = np.random.default_rng(1)
    a_dim = src.action_space.shape[0]
    for _ in range(20):
        src.step(rng.uniform(-1, 1, a_dim).astype(np.float32))
    state = src.physics_state()
    if task == "finger-turn_hard":
        # The per-episode target lives in the model, not in qpos.
        assert set(state["model"]["site_pos"]) == {"target"}
        assert not np.array_equal(
            dst.physics_state()["model"]["site_pos"]["target"],
            state["model"]["site_pos"]["target"],
        )
    dst.set_physics_state(state)
    dst.set_step_count(src.step_count())
    # (Right after the set, acceleration-stage sensors such as touch come
    # from a forward pass, as after dm_control's set_state; from the next
    # step on everything is equal.)
    for _ in range(30):
        a = rng.uniform(-1, 1, a_dim).astype(np.float32)
        o1, r1, *_ = src.step(a)
        o2, r2, *_ = dst.step(a)
        # Equal to round-off: MuJoCo's derived quantities of the forward
        # pass (fish's fluid forces) may differ in the last bits.
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-5)
        assert abs(r1 - r2) < 1e-5


def test_physics_state_from_plain_python_values():
    env = dac_rs.make("pendulum-swingup", seed=0)
    env.reset()
    state = env.physics_state()
    state = {k: (v if k in ("time", "model") else [float(x) for x in v]) for k, v in state.items()}
    state["qpos"] = [0.0]  # the pole points up at qpos 0
    state["qvel"] = [0.0]
    env.set_physics_state(state)
    assert env.current_reward() == 1.0


@pytest.mark.parametrize("task", ["cheetah-run", "finger-spin"])
def test_render(task):
    env = dac_rs.make(task, seed=0, render_mode="rgb_array", width=80, height=60)
    env.reset()
    frame = env.render()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # a picture, not a blank
    env.step(np.ones(env.action_space.shape, np.float32))
    assert env.render().shape == (60, 80, 3)
    assert dac_rs.make(task, seed=0).render() is None  # no render_mode
