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
    spec = gym.spec("dac_rs/walker-walk-v0")
    assert spec.max_episode_steps == 1000 and spec.kwargs == {"task": "walker-walk"}
    assert spec.vector_entry_point == "dac_rs.envs:DmcVectorEnv"
    assert gym.spec("dac_rs/pendulum-v0").max_episode_steps == 200
    assert env.spec.max_episode_steps == 1000 and isinstance(env.unwrapped, dac_rs.DmcEnv)
    check_env(env.unwrapped)
    # make_vec reaches the project's vector env through vector_entry_point,
    # with the make kwargs; Gymnasium's own SyncVectorEnv where asked.
    venv = gym.make_vec("dac_rs/walker-walk-v0", 3, action_repeat=2, seed=5)
    assert isinstance(venv, dac_rs.DmcVectorEnv) and venv.num_envs == 3
    assert venv.spec.id == "dac_rs/walker-walk-v0"
    assert venv.reset(seed=0)[0].shape == (3, 24)
    sync = gym.make_vec("dac_rs/walker-walk-v0", 2, vectorization_mode="sync")
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    with pytest.raises(ValueError, match="max_episode_steps: 10 is below the task's own episode of 500"):
        gym.make_vec("dac_rs/walker-walk-v0", 2, action_repeat=2, max_episode_steps=10)


# dm_control's control timesteps (each suite file's _CONTROL_TIMESTEP, or
# the model's timestep where it steps once): one `step` is action_repeat
# of them; the pendulum's is gym's dt.
CONTROL_TIMESTEP = {
    "cheetah-run": 0.01, "walker-walk": 0.025, "finger-spin": 0.02,
    "humanoid-walk": 0.025, "quadruped-run": 0.02, "cartpole-swingup": 0.01, "pendulum": 0.05,
}


@pytest.mark.parametrize("task", sorted(CONTROL_TIMESTEP))
def test_render_fps_is_the_tasks_control_rate(task):
    for repeat in (1, 2):
        fps = 1 / (CONTROL_TIMESTEP[task] * repeat)
        assert dac_rs.make(task, seed=0, action_repeat=repeat).metadata["render_fps"] == pytest.approx(fps)
        venv = dac_rs.make_vec(task, 2, seed=0, action_repeat=repeat, threads=1)
        assert venv.metadata["render_fps"] == pytest.approx(fps)


def _gymnasium_sync(task, n, seed, mode):
    """Gymnasium's own vector env over single dac_rs envs: the reference
    implementation of seeding and autoreset."""
    fns = [lambda i=i: dac_rs.make(task, seed=seed + i, action_repeat=4) for i in range(n)]
    return gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode(mode))


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_make_vec_equals_gymnasiums_sync_vector_env(mode):
    n, task, seed = 3, "cartpole-swingup", 2
    ours = gym.make_vec(f"dac_rs/{task}-v0", n, seed=seed, action_repeat=4,
                        autoreset_mode=gym.vector.AutoresetMode(mode))
    theirs = _gymnasium_sync(task, n, seed, mode)
    rng = np.random.default_rng(1)
    # An int seed, a seed list with a None (that env continues its
    # generator), and no seed.
    for reset_seed in (7, [3, None, 9], None):
        a, b = ours.reset(seed=reset_seed)[0], theirs.reset(seed=reset_seed)[0]
        assert np.array_equal(a, b), reset_seed
        ends = 0
        for t in range(300):
            action = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
            got, want = ours.step(action), theirs.step(action)
            for k in range(4):
                assert np.array_equal(got[k], want[k]), (reset_seed, t, k)
            if mode == "SameStep" and want[4].get("_final_obs") is not None and want[4]["_final_obs"].any():
                ends += 1
                assert np.array_equal(got[4]["_final_obs"], want[4]["_final_obs"])
                for i in np.flatnonzero(want[4]["_final_obs"]):
                    assert np.array_equal(got[4]["final_obs"][i], want[4]["final_obs"][i])
            done = got[2] | got[3]
            if mode == "Disabled" and done.any():
                ends += 1
                mask = {"reset_mask": done}
                assert np.array_equal(ours.reset(options=mask)[0], theirs.reset(options=mask)[0])
            if mode == "NextStep":
                ends += int(done.any())
        assert ends > 0, "the run crossed an episode end"
    with pytest.raises(ValueError, match="a list of 2 seeds for 3 environments"):
        ours.reset(seed=[1, 2])
    with pytest.raises(TypeError, match="list entries must be int or None"):
        ours.reset(seed=[1, 2.5, 3])


def test_automatic_threads_step_a_cheap_task_serially():
    venv = dac_rs.make_vec("pendulum", 8, seed=0)
    venv.reset(seed=0)
    cores = len(os.sched_getaffinity(0))
    assert venv.stepping == ("probing" if cores > 1 else "serial")
    for _ in range(32):
        venv.step(venv.action_space.sample())
    # A pendulum step (well under a microsecond) never pays for the hand-off.
    assert venv.stepping == "serial"
    if cores > 1:
        # Timed again after 4096 steps (what else runs on the machine changes).
        actions = np.zeros((8, 1), np.float32)
        for _ in range(4095):
            venv.step(actions)
        assert venv.stepping == "serial"
        venv.step(actions)
        assert venv.stepping == "probing"
        for _ in range(32):
            venv.step(actions)
        assert venv.stepping == "serial"
    assert dac_rs.make_vec("pendulum", 8, seed=0, threads=1).stepping == "serial"
    if cores > 1:
        assert dac_rs.make_vec("pendulum", 8, seed=0, threads=2).stepping == "parallel"


def test_automatic_threads_give_the_same_steps():
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (40, 4, 6)).astype(np.float32)
    runs = []
    for threads in (None, 1):
        venv = dac_rs.make_vec("cheetah-run", 4, seed=0, threads=threads)
        obs = [venv.reset(seed=0)[0]]
        obs += [venv.step(a)[0] for a in actions]
        runs.append(np.stack(obs))
    assert np.array_equal(runs[0], runs[1])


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
