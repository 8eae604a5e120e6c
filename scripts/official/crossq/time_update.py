"""Times the authors' CrossQ update (github.com/adityab/CrossQ) per gradient step.

Builds `train.py --algo crossq`'s networks (critics [2048, 2048], actor
[256, 256], batch 256, float32) with the official modules and runs the
official jitted `SAC._train` three gradient steps at a time (one actor and
temperature step per call, as policy delay 3), after its compilation, on a
fixed batch. Prints milliseconds per gradient step. Pin it to one core with
`taskset -c 0` and XLA's single-thread flags (scripts/official/crossq/README.md).

Usage: python time_update.py --official-dir CROSSQ_CHECKOUT [--obs 17 --action 6 --calls 20]
"""

import argparse
import sys
import time

from record_fixture import stub_stable_baselines3


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--official-dir", required=True)
    p.add_argument("--obs", type=int, default=17)
    p.add_argument("--action", type=int, default=6)
    p.add_argument("--calls", type=int, default=20)
    args = p.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np
    import optax
    import flax

    stub_stable_baselines3()
    sys.path.insert(0, args.official_dir)
    import sbx.sac.policies as pol
    from sbx.sac.sac import SAC, EntropyCoef
    from sbx.sac.utils import activation_fn
    from sbx.common.type_aliases import ActorTrainState, RLTrainState, ReplayBufferSamplesNp
    from flax.training.train_state import TrainState

    obs_dim, act_dim, batch, steps = args.obs, args.action, 256, 3
    key = jax.random.PRNGKey(0)
    key, actor_key, qf_key, bn_key, ent_key = jax.random.split(key, 5)
    actor = pol.Actor(action_dim=act_dim, net_arch=[256, 256], use_batch_norm=True,
                      batch_norm_momentum=0.99, bn_mode="brn_actor")
    qf = pol.VectorCritic(net_arch=[2048, 2048], activation_fn=activation_fn["relu"],
                          use_batch_norm=True, batch_norm_momentum=0.99,
                          batch_norm_mode="brn_actor", n_critics=2)
    o0, a0 = jnp.zeros((1, obs_dim)), jnp.zeros((1, act_dim))
    av = actor.init({"params": actor_key, "batch_stats": bn_key}, o0, train=False)
    qv = qf.init({"params": qf_key, "batch_stats": bn_key}, o0, a0, train=False)
    tx = lambda: optax.adam(learning_rate=1e-3, b1=0.5, b2=0.999)
    actor_state = ActorTrainState.create(apply_fn=actor.apply, params=av["params"],
                                         batch_stats=av["batch_stats"], tx=tx())
    qf_state = RLTrainState.create(apply_fn=qf.apply, params=qv["params"],
                                   batch_stats=qv["batch_stats"], target_params=qv["params"],
                                   target_batch_stats=qv["batch_stats"], tx=tx())
    ent = EntropyCoef(1.0)
    ent_state = TrainState.create(apply_fn=ent.apply, params=ent.init(ent_key)["params"],
                                  tx=optax.adam(learning_rate=1e-3))
    rng = np.random.default_rng(0)
    n = batch * steps
    data = ReplayBufferSamplesNp(
        rng.normal(size=(n, obs_dim)).astype(np.float32),
        rng.uniform(-1, 1, size=(n, act_dim)).astype(np.float32),
        rng.normal(size=(n, obs_dim)).astype(np.float32),
        np.zeros(n, np.float32),
        rng.normal(size=n).astype(np.float32),
    )
    delay = flax.core.FrozenDict({steps - 1: True})

    def call(qf_state, actor_state, ent_state, key):
        out = SAC._train(True, False, False, 0.99, 1.0, -float(act_dim), steps, data, delay,
                         qf_state, actor_state, ent_state, key, jnp.min)
        jax.block_until_ready(out[0].params)
        return out[:4]

    t0 = time.time()
    qf_state, actor_state, ent_state, key = call(qf_state, actor_state, ent_state, key)
    print(f"compile and first call: {time.time() - t0:.1f} s", flush=True)
    t0 = time.time()
    for _ in range(args.calls):
        qf_state, actor_state, ent_state, key = call(qf_state, actor_state, ent_state, key)
    per_step = (time.time() - t0) / (args.calls * steps)
    print(f"{per_step * 1e3:.1f} ms per CrossQ gradient step (official, obs {obs_dim}, "
          f"action {act_dim}, {args.calls * steps} steps)")


if __name__ == "__main__":
    main()
