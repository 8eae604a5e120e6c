"""Records CrossQ update fixtures from the authors' code (github.com/adityab/CrossQ).

Runs the official modules and update functions unchanged: `sbx/sac/policies.py`'s
`Actor`, `VectorCritic` and `BatchRenorm`, and `sbx/sac/sac.py`'s
`SAC.update_critic`, `SAC.update_actor` and `SAC.update_temperature`, with
`train.py`'s `crossq` settings (policy delay 3, Adam beta1 0.5, batch-renorm
momentum 0.99, `brn_actor`, joint forward pass, tau 1). Small networks, in
float64 (`jax_enable_x64`, parameters cast after init), jit disabled so the
Tanh-Normal's standard-normal draws can be recorded: the sampler is replaced
by one that takes the next recorded draw, `tanh(mean + std * eps)`, the same
reparameterisation tfp's sample makes, through the Tanh bijector (whose
cache then gives log_prob the pre-tanh value, as in the official runs). Gradients are read from a pass-through
transformation chained before Adam, so the update itself is untouched.

The authors' package imports stable_baselines3 (and torch) for its training
loop only; the functions recorded here do not use it, so its modules are
stand-ins (empty classes) in this script.

Usage (in a throw-away venv, see scripts/official/crossq/README.md):
    python record_fixture.py --official-dir CROSSQ_CHECKOUT --out FILE.json [--renorm]
"""

import argparse
import json
import sys
import types


def stub_stable_baselines3():
    """Empty stand-ins for the SB3 names `sbx` imports at module level."""

    class Stub(types.ModuleType):
        def __getattr__(self, name):
            if name.startswith("__"):
                raise AttributeError(name)
            cls = type(name, (), {"__init__": lambda self, *a, **k: None})
            setattr(self, name, cls)
            return cls

    for name in [
        "stable_baselines3",
        "stable_baselines3.common",
        "stable_baselines3.common.buffers",
        "stable_baselines3.common.noise",
        "stable_baselines3.common.type_aliases",
        "stable_baselines3.common.off_policy_algorithm",
        "stable_baselines3.common.on_policy_algorithm",
        "stable_baselines3.common.policies",
        "stable_baselines3.common.preprocessing",
        "stable_baselines3.common.utils",
        "stable_baselines3.common.callbacks",
        "stable_baselines3.common.vec_env",
        "stable_baselines3.common.evaluation",
    ]:
        sys.modules[name] = Stub(name)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--official-dir", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--renorm", action="store_true",
                   help="start every BatchRenorm layer one pass before its 100k warm-up "
                        "ends, so the updates cross into renormalisation")
    args = p.parse_args()

    import jax
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_disable_jit", True)
    import jax.numpy as jnp
    import numpy as np
    import optax
    import flax

    stub_stable_baselines3()
    sys.path.insert(0, args.official_dir)
    import sbx.sac.policies as pol
    from sbx.sac.sac import SAC, EntropyCoef
    from sbx.sac.utils import activation_fn
    from sbx.common.type_aliases import ActorTrainState, RLTrainState
    from flax.training.train_state import TrainState

    OBS, ACT, BATCH = 5, 2, 8
    ACTOR, CRITIC, CRITICS = [8, 8], [16, 16], 2
    UPDATES, POLICY_DELAY = 6, 3
    LR, B1, B2, MOMENTUM, GAMMA = 1e-3, 0.5, 0.999, 0.99, 0.99

    draws = []  # the standard-normal draws, in the order the update takes them
    used = []

    class RecordedTanhNormal(pol.TanhTransformedDistribution):
        def sample(self, seed=None, sample_shape=()):
            eps = draws.pop(0)
            used.append(eps)
            base = self.distribution
            # Through the bijector, as tfp's own sample: it caches the pre-tanh
            # value, which log_prob of this sample then reads back.
            return self.bijector.forward(base.mean() + base.stddev() * eps)

    pol.TanhTransformedDistribution = RecordedTanhNormal

    def recorder():
        """Passes gradients through and keeps the last ones in its state."""
        def init(params):
            return jax.tree_util.tree_map(jnp.zeros_like, params)

        def update(updates, state, params=None):
            return updates, updates

        return optax.GradientTransformation(init, update)

    def tx():
        return optax.chain(recorder(), optax.adam(learning_rate=LR, b1=B1, b2=B2))

    def to_f64(tree):
        return jax.tree_util.tree_map(
            lambda x: jnp.asarray(x, jnp.float64)
            if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else jnp.asarray(x), tree)

    rng = np.random.default_rng(7)
    key = jax.random.PRNGKey(0)
    key, actor_key, qf_key, bn_key, ent_key = jax.random.split(key, 5)
    obs0 = jnp.zeros((1, OBS))
    act0 = jnp.zeros((1, ACT))
    actor = pol.Actor(action_dim=ACT, net_arch=ACTOR, use_batch_norm=True,
                      batch_norm_momentum=MOMENTUM, bn_mode="brn_actor")
    av = to_f64(actor.init({"params": actor_key, "batch_stats": bn_key}, obs0, train=False))
    qf = pol.VectorCritic(net_arch=CRITIC, activation_fn=activation_fn["relu"], use_batch_norm=True,
                          batch_norm_momentum=MOMENTUM, batch_norm_mode="brn_actor",
                          n_critics=CRITICS)
    qv = to_f64(qf.init({"params": qf_key, "batch_stats": bn_key}, obs0, act0, train=False))

    if args.renorm:
        def past_warmup(path, x):
            return jnp.full_like(x, 99_999) if path[-1].key == "steps" else x
        av = {**av, "batch_stats": jax.tree_util.tree_map_with_path(past_warmup, av["batch_stats"])}
        qv = {**qv, "batch_stats": jax.tree_util.tree_map_with_path(past_warmup, qv["batch_stats"])}

    actor_state = ActorTrainState.create(apply_fn=actor.apply, params=av["params"],
                                         batch_stats=av["batch_stats"], tx=tx())
    qf_state = RLTrainState.create(apply_fn=qf.apply, params=qv["params"],
                                   batch_stats=qv["batch_stats"],
                                   target_params=qv["params"], target_batch_stats=qv["batch_stats"],
                                   tx=tx())
    ent = EntropyCoef(1.0)
    ent_state = TrainState.create(apply_fn=ent.apply, params=to_f64(ent.init(ent_key)["params"]),
                                  tx=optax.adam(learning_rate=LR))
    target_entropy = -float(ACT)

    # Observations with one wide, offset feature so that the renormalisation
    # clips r and d once warmed up.
    spread = np.array([1.0, 1.0, 1.0, 6.0, 1.0])
    offset = np.array([0.0, 0.0, 0.0, 8.0, 0.0])

    def f32(x):
        # The project's replay batches are float32: both sides read the same values.
        return np.asarray(x, np.float32).astype(np.float64)

    def batch():
        return {k: f32(v) for k, v in {
            "obs": rng.normal(size=(BATCH, OBS)) * spread + offset,
            "action": rng.uniform(-0.95, 0.95, size=(BATCH, ACT)),
            "reward": rng.normal(size=BATCH),
            "done": (rng.uniform(size=BATCH) < 0.25).astype(np.float64),
            "next_obs": rng.normal(size=(BATCH, OBS)) * spread + offset,
        }.items()}

    def tree(x):
        return jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), flax.core.unfreeze(x))

    record = {
        "source": "github.com/adityab/CrossQ sbx/sac (train.py --algo crossq), float64",
        "sizes": {"obs": OBS, "action": ACT, "batch": BATCH, "actor": ACTOR,
                  "critic": CRITIC, "critics": CRITICS, "policy_delay": POLICY_DELAY},
        "hyper": {"lr": LR, "beta1": B1, "beta2": B2, "momentum": MOMENTUM, "gamma": GAMMA,
                  "target_entropy": target_entropy, "renorm_start": bool(args.renorm)},
        "initial": {"actor": tree(actor_state.params), "actor_stats": tree(actor_state.batch_stats),
                    "critic": tree(qf_state.params), "critic_stats": tree(qf_state.batch_stats),
                    "log_ent_coef": float(ent_state.params["log_ent_coef"])},
        "updates": [],
    }
    for n in range(UPDATES):
        b = batch()
        draws.append(rng.normal(size=(BATCH, ACT)))
        used.clear()
        qf_state, metrics, key = SAC.update_critic(
            True, False, False, GAMMA, actor_state, qf_state, ent_state,
            b["obs"], b["action"], b["next_obs"], b["reward"], b["done"], key)
        qf_state = SAC.soft_update(1.0, qf_state)
        step = {"batch": {k: v.tolist() for k, v in b.items()},
                "critic_noise": used[0].tolist(),
                "critic_loss": float(metrics["critic_loss"]),
                "critic_grads": tree(qf_state.opt_state[0]),
                "critic": tree(qf_state.params), "critic_stats": tree(qf_state.batch_stats)}
        if (n + 1) % POLICY_DELAY == 0:
            draws.append(rng.normal(size=(BATCH, ACT)))
            used.clear()
            actor_state, qf_state, actor_loss, key, entropy = SAC.update_actor(
                actor_state, qf_state, ent_state, b["obs"], key, jnp.min, False)
            ent_state, _ = SAC.update_temperature(target_entropy, ent_state, entropy)
            step.update({"actor_noise": used[0].tolist(), "actor_loss": float(actor_loss),
                         "entropy": float(entropy), "actor_grads": tree(actor_state.opt_state[0]),
                         "actor": tree(actor_state.params),
                         "actor_stats": tree(actor_state.batch_stats),
                         "log_ent_coef": float(ent_state.params["log_ent_coef"])})
        record["updates"].append(step)
    for s in record["updates"]:
        for k in ("critic_loss", "actor_loss"):
            if k in s and not np.isfinite(s[k]):
                raise SystemExit(f"non-finite {k}: pick another seed")
    with open(args.out, "w") as f:
        json.dump(record, f, indent=None, separators=(",", ":"))
    print(f"wrote {args.out}: {UPDATES} updates, renorm_start={args.renorm}")


if __name__ == "__main__":
    main()
