"""Times the authors' SimbaV2 update (github.com/dojeon-ai/SimbaV2) per gradient step.

Builds the released DMC networks (actor 128 x 1 block, critic 512 x 2 blocks,
101 bins, one critic, batch 256, float32) with the official
`_init_simbav2_networks` and runs the official jitted
`_update_simbav2_networks` on a fixed batch after its compilation. Prints
milliseconds per update. Pin it to one core with `taskset -c 0` and XLA's
single-thread flags (scripts/official/simbav2/README.md).

Usage: python time_update.py --official-dir SIMBAV2_CHECKOUT [--obs 17 --action 6 --calls 50]
"""

import argparse
import math
import sys
import time


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--official-dir", required=True)
    p.add_argument("--obs", type=int, default=17)
    p.add_argument("--action", type=int, default=6)
    p.add_argument("--calls", type=int, default=50)
    args = p.parse_args()

    import jax
    import numpy as np

    sys.path.insert(0, args.official_dir)
    from scale_rl.agents.simbaV2.simbaV2_agent import (
        SimbaV2Config, _init_simbav2_networks, _update_simbav2_networks)

    cfg = SimbaV2Config(
        seed=0, normalize_observation=True, normalize_reward=True, normalized_g_max=5.0,
        load_only_param=True, load_param_key=None, load_observation_normalizer=True,
        load_reward_normalizer=True, learning_rate_init=1e-4, learning_rate_end=5e-5,
        learning_rate_decay_rate=1.0, learning_rate_decay_step=1_000_000,
        actor_num_blocks=1, actor_hidden_dim=128, actor_c_shift=3.0,
        actor_scaler_init=math.sqrt(2 / 128), actor_scaler_scale=math.sqrt(2 / 128),
        actor_alpha_init=0.5, actor_alpha_scale=1 / math.sqrt(128), actor_bc_alpha=0.0,
        critic_use_cdq=False, critic_num_blocks=2, critic_hidden_dim=512, critic_c_shift=3.0,
        critic_num_bins=101, critic_min_v=-5.0, critic_max_v=5.0,
        critic_scaler_init=math.sqrt(2 / 512), critic_scaler_scale=math.sqrt(2 / 512),
        critic_alpha_init=1 / 3, critic_alpha_scale=1 / math.sqrt(512), target_tau=0.005,
        temp_initial_value=0.01, temp_target_entropy=-0.5 * args.action,
        temp_target_entropy_coef=-0.5, gamma=0.99, n_step=1)
    rng, actor, critic, target, temperature = _init_simbav2_networks(args.obs, args.action, cfg)
    data = np.random.default_rng(0)
    n = 256
    batch = {
        "observation": data.normal(size=(n, args.obs)).astype(np.float32),
        "action": data.uniform(-1, 1, size=(n, args.action)).astype(np.float32),
        "reward": data.normal(size=n).astype(np.float32),
        "terminated": np.zeros(n, np.float32),
        "next_observation": data.normal(size=(n, args.obs)).astype(np.float32),
    }

    def call(rng, actor, critic, target, temperature):
        out = _update_simbav2_networks(
            rng=rng, actor=actor, critic=critic, target_critic=target, temperature=temperature,
            batch=batch, gamma=0.99, n_step=1, actor_bc_alpha=0.0, critic_use_cdq=False,
            critic_min_v=-5.0, critic_max_v=5.0, critic_num_bins=101, target_tau=0.005,
            temp_target_entropy=-0.5 * args.action)
        jax.block_until_ready(out[2].params)
        return out[:5]

    t0 = time.time()
    state = call(rng, actor, critic, target, temperature)
    print(f"compile and first call: {time.time() - t0:.1f} s", flush=True)
    t0 = time.time()
    for _ in range(args.calls):
        state = call(*state)
    per = (time.time() - t0) / args.calls
    print(f"{per * 1e3:.1f} ms per SimbaV2 update (official, obs {args.obs}, action {args.action}, "
          f"{args.calls} updates)")


if __name__ == "__main__":
    main()
