"""dac_rs.ReplayBuffer: dac-core's ring from Python, numpy in and out."""

import numpy as np
import pytest

import dac_rs


def test_rows_go_in_and_samples_come_out_as_the_batch_agent_update_takes():
    buf = dac_rs.ReplayBuffer(obs_dim=3, action_dim=2, capacity=4, seed=0)
    assert (len(buf), buf.capacity, buf.obs_dim, buf.action_dim) == (0, 4, 3, 2)
    # Row k holds k everywhere; float64 in (Gymnasium MuJoCo's dtype).
    for k in range(3):
        buf.add(np.full(3, k, np.float64), np.full(2, k / 10), float(k), np.full(3, k + 0.5), k == 2)
    buf.add(np.full((3, 3), 7.0), np.full((3, 2), 0.7), np.full(3, 7.0), np.full((3, 3), 7.5),
            np.array([False, False, False]))
    # Capacity 4: the six rows overwrite the oldest two (k = 0 and 1),
    # leaving k = 2 and the three rows of 7.
    assert len(buf) == 4
    b = buf.sample(512)
    assert set(b) == {"obs", "action", "reward", "next_obs", "mask"}
    assert b["obs"].shape == (512, 3) and b["action"].shape == (512, 2) and b["reward"].shape == (512,)
    assert all(v.dtype == np.float32 for v in b.values())
    assert set(b["reward"].tolist()) == {2.0, 7.0}
    # One transition: its row agrees across columns; only k = 2 is terminal.
    for i in range(512):
        k = b["reward"][i]
        assert (b["obs"][i] == k).all() and (b["next_obs"][i] == k + 0.5).all()
        assert b["mask"][i] == (0.0 if k == 2.0 else 1.0)
        assert np.allclose(b["action"][i], k / 10)
    # Both kinds are drawn (uniform over the 4 rows: 1 of 4 is k = 2).
    assert 60 < (b["reward"] == 2.0).sum() < 200


def test_the_same_seed_draws_the_same_batches():
    def draws(seed):
        buf = dac_rs.ReplayBuffer(2, 1, 100, seed=seed)
        for k in range(100):
            buf.add([k, k], [0.0], k, [k, k], False)
        return buf.sample(64)["reward"]

    assert (draws(3) == draws(3)).all() and not (draws(3) == draws(4)).all()


def test_a_buffer_feeds_agent_update():
    agent = dac_rs.Agent("sac", 3, 1, seed=0, config={"sac": {"common": {"batch_size": 8, "actor_hidden": [8], "critic_hidden": [8]}}})
    buf = dac_rs.ReplayBuffer(3, 1, 10)
    buf.add(np.ones((10, 3)), np.zeros((10, 1)), np.ones(10), np.ones((10, 3)), np.zeros(10, bool))
    assert np.isfinite(agent.update(buf.sample(agent.batch_size))["critic_loss"])


def test_bad_input_is_refused_by_name_and_stores_nothing():
    buf = dac_rs.ReplayBuffer(3, 2, 10)
    with pytest.raises(ValueError, match=r"next_obs: entry 1 is NaN; allowed: finite numbers"):
        buf.add(np.zeros(3), np.zeros(2), 0.0, np.array([0.0, np.nan, 0.0]), False)
    with pytest.raises(ValueError, match=r"action: expected shape \(2,\) or \(n, 2\), got \(3,\)"):
        buf.add(np.zeros(3), np.zeros(3), 0.0, np.zeros(3), False)
    with pytest.raises(ValueError, match="reward: 1 rows, but obs has 2"):
        buf.add(np.zeros((2, 3)), np.zeros((2, 2)), 0.0, np.zeros((2, 3)), [False, False])
    with pytest.raises(ValueError, match="terminated: 1 values, but obs has 2 rows"):
        buf.add(np.zeros((2, 3)), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 3)), [False])
    assert len(buf) == 0
    with pytest.raises(ValueError, match="the buffer is empty"):
        buf.sample(4)
    with pytest.raises(ValueError, match="capacity=0.*allowed: each at least 1"):
        dac_rs.ReplayBuffer(3, 2, 0)
