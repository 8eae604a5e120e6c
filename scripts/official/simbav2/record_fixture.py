"""Records SimbaV2 update fixtures from the authors' code (github.com/dojeon-ai/SimbaV2).

Runs the official modules and update functions unchanged:
`scale_rl/agents/simbaV2/simbaV2_network.py`'s `SimbaV2Actor`, `SimbaV2Critic`,
`SimbaV2DoubleCritic` and `SimbaV2Temperature`, initialised and projected by
`simbaV2_agent.py`'s `_init_simbav2_networks` steps, and `simbaV2_update.py`'s
`update_actor`, `update_temperature`, `update_critic` and
`update_target_network` in `_update_simbav2_networks`'s order, with Adam on
optax's linear learning-rate schedule. Small networks, float64
(`jax_enable_x64`, parameters cast after init), jit disabled so that the
Tanh-Normal's standard-normal draws can be recorded: the sampler takes the
next recorded draw through the distribution's own bijector (whose cache gives
`log_prob` the pre-tanh value, as in the official runs). Gradients are the
`_grads` the official `Network.apply_gradient` returns.

Usage (in a throw-away venv, see scripts/official/simbav2/README.md):
    python record_fixture.py --official-dir SIMBAV2_CHECKOUT --out FILE.json [--cdq]
"""

import argparse
import json
import math
import sys


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--official-dir", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--cdq", action="store_true",
                   help="clipped double Q (critic_use_cdq, the episodic tasks' setting)")
    args = p.parse_args()

    import jax
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_disable_jit", True)
    import jax.numpy as jnp
    import numpy as np
    import optax
    import flax

    sys.path.insert(0, args.official_dir)
    import scale_rl.agents.simbaV2.simbaV2_layer as layer
    from scale_rl.agents.jax_utils.network import Network
    from scale_rl.agents.simbaV2.simbaV2_network import (
        SimbaV2Actor, SimbaV2Critic, SimbaV2DoubleCritic, SimbaV2Temperature)
    from scale_rl.agents.simbaV2.simbaV2_update import (
        l2normalize_network, update_actor, update_critic, update_target_network,
        update_temperature)

    OBS, ACT, BATCH, UPDATES = 4, 2, 8, 4
    A_BLOCKS, A_HIDDEN, C_BLOCKS, C_HIDDEN, BINS = 1, 4, 2, 8, 11
    G_MAX, C_SHIFT, TAU, GAMMA = 5.0, 3.0, 0.005, 0.99
    LR_INIT, LR_END, LR_STEPS = 1e-4, 5e-5, 3
    TEMP_INIT = 0.01
    target_entropy = -0.5 * ACT

    draws, used = [], []
    tfd = layer.tfd

    class RecordedTransformed(tfd.TransformedDistribution):
        def sample(self, seed=None, sample_shape=()):
            eps = draws.pop(0)
            used.append(eps)
            base = self.distribution
            return self.bijector.forward(base.mean() + base.stddev() * eps)

    class Shim:
        def __getattr__(self, name):
            return RecordedTransformed if name == "TransformedDistribution" else getattr(tfd, name)

    layer.tfd = Shim()

    def schedule():
        return optax.linear_schedule(init_value=LR_INIT, end_value=LR_END,
                                     transition_steps=LR_STEPS)

    def to_f64(tree):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), tree)

    def create(net_def, inputs, tx):
        n = Network.create(network_def=net_def, network_inputs=inputs, tx=tx)
        n = n.replace(params=to_f64(n.params))
        if tx is not None:
            n = n.replace(opt_state=tx.init(n.params))
        return n

    o0, a0 = jnp.zeros((1, OBS)), jnp.zeros((1, ACT))
    rng = jax.random.PRNGKey(0)
    rng, actor_key, critic_key, temp_key = jax.random.split(rng, 4)
    actor = create(SimbaV2Actor(
        num_blocks=A_BLOCKS, hidden_dim=A_HIDDEN, action_dim=ACT, c_shift=C_SHIFT,
        scaler_init=math.sqrt(2 / A_HIDDEN), scaler_scale=math.sqrt(2 / A_HIDDEN),
        alpha_init=1 / (A_BLOCKS + 1), alpha_scale=1 / math.sqrt(A_HIDDEN)),
        {"rngs": actor_key, "observations": o0}, optax.adam(learning_rate=schedule()))
    critic_kwargs = dict(
        num_blocks=C_BLOCKS, hidden_dim=C_HIDDEN, c_shift=C_SHIFT, num_bins=BINS,
        min_v=-G_MAX, max_v=G_MAX, scaler_init=math.sqrt(2 / C_HIDDEN),
        scaler_scale=math.sqrt(2 / C_HIDDEN), alpha_init=1 / (C_BLOCKS + 1),
        alpha_scale=1 / math.sqrt(C_HIDDEN))
    critic_def = SimbaV2DoubleCritic(**critic_kwargs) if args.cdq else SimbaV2Critic(**critic_kwargs)
    inputs = {"rngs": critic_key, "observations": o0, "actions": a0}
    critic = create(critic_def, inputs, optax.adam(learning_rate=schedule()))
    target = create(critic_def, inputs, None)
    temperature = create(SimbaV2Temperature(TEMP_INIT), {"rngs": temp_key},
                         optax.adam(learning_rate=schedule()))
    actor, critic, target = (l2normalize_network(n) for n in (actor, critic, target))

    data = np.random.default_rng(11)

    def f32(x):
        # The project's replay batches are float32: both sides read the same values.
        return np.asarray(x, np.float32).astype(np.float64)

    def batch():
        return {k: f32(v) for k, v in {
            "observation": data.normal(size=(BATCH, OBS)),
            "action": data.uniform(-0.95, 0.95, size=(BATCH, ACT)),
            "reward": data.normal(size=BATCH) * 2.0,
            "terminated": (data.uniform(size=BATCH) < 0.25).astype(np.float64),
            "next_observation": data.normal(size=(BATCH, OBS)),
        }.items()}

    def tree(x):
        return jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), flax.core.unfreeze(x))

    record = {
        "source": "github.com/dojeon-ai/SimbaV2 scale_rl/agents/simbaV2, float64",
        "sizes": {"obs": OBS, "action": ACT, "batch": BATCH, "actor_blocks": A_BLOCKS,
                  "actor_hidden": A_HIDDEN, "critic_blocks": C_BLOCKS,
                  "critic_hidden": C_HIDDEN, "bins": BINS, "cdq": bool(args.cdq)},
        "hyper": {"g_max": G_MAX, "c_shift": C_SHIFT, "tau": TAU, "gamma": GAMMA,
                  "lr_init": LR_INIT, "lr_end": LR_END, "lr_steps": LR_STEPS,
                  "temp_init": TEMP_INIT, "target_entropy": target_entropy},
        "initial": {"actor": tree(actor.params), "critic": tree(critic.params),
                    "target": tree(target.params), "temperature": tree(temperature.params)},
        "updates": [],
    }
    for _ in range(UPDATES):
        b = batch()
        draws.extend([data.normal(size=(BATCH, ACT)), data.normal(size=(BATCH, ACT))])
        used.clear()
        key = jax.random.PRNGKey(1)
        actor, actor_info = update_actor(key=key, actor=actor, critic=critic,
                                         temperature=temperature, batch=b,
                                         use_cdq=args.cdq, bc_alpha=0.0)
        temperature, temp_info = update_temperature(
            temperature=temperature, entropy=actor_info["actor/entropy"],
            target_entropy=target_entropy)
        critic, critic_info = update_critic(
            key=key, actor=actor, critic=critic, target_critic=target,
            temperature=temperature, batch=b, use_cdq=args.cdq, min_v=-G_MAX, max_v=G_MAX,
            num_bins=BINS, gamma=GAMMA, n_step=1)
        target, _ = update_target_network(network=critic, target_network=target,
                                          target_tau=TAU)
        record["updates"].append({
            "batch": {k: v.tolist() for k, v in b.items()},
            "actor_noise": used[0].tolist(), "critic_noise": used[1].tolist(),
            "actor_loss": float(actor_info["actor/loss"]),
            "entropy": float(actor_info["actor/entropy"]),
            "critic_loss": float(critic_info["critic/loss"]),
            "actor_grads": tree(actor_info["_grads"]),
            "critic_grads": tree(critic_info["_grads"]),
            "temperature_grads": tree(temp_info["_grads"]),
            "actor": tree(actor.params), "critic": tree(critic.params),
            "target": tree(target.params), "temperature": tree(temperature.params),
        })
    for s in record["updates"]:
        for k in ("critic_loss", "actor_loss"):
            if not np.isfinite(s[k]):
                raise SystemExit(f"non-finite {k}")
    with open(args.out, "w") as f:
        json.dump(record, f, separators=(",", ":"))
    print(f"wrote {args.out}: {UPDATES} updates, cdq={args.cdq}")


if __name__ == "__main__":
    main()
