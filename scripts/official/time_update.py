"""Times the authors' DAC and SAC (github.com/naumix/Decoupled-Actor-Critic) or
BRO (github.com/naumix/BiggerRegularizedOptimistic) update per gradient step.

Builds the learner exactly as that repository's `train_parallel.py` does
(one seed, its config file's and flags' defaults: DAC and SAC with
`configs/sac_default.py`, hidden (256, 256), batch 256; BRO with
`configs/bro_default.py`, batch 128) and calls its `update` on fixed
batches of `--updates` gradient steps, as `train_parallel.py` does once per
agent step with `--updates_per_step`, after the call that compiles it.
Prints milliseconds per gradient step. Pin it to one core with `taskset -c 0`
and XLA's single-thread flags (scripts/official/README.md, "Timing the
update"); on two cores, `taskset -c 0,1` without them.

Usage: python time_update.py --official-dir CHECKOUT --algo DAC|SAC|BRO
           [--obs 17 --action 6 --updates 3 --calls 20]
"""

import argparse
import os
import sys
import time


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--official-dir", required=True)
    p.add_argument("--algo", required=True, choices=["DAC", "SAC", "BRO"])
    p.add_argument("--obs", type=int, default=17)
    p.add_argument("--action", type=int, default=6)
    p.add_argument("--updates", type=int, default=3,
                   help="gradient steps per call (train_parallel.py's --updates_per_step)")
    p.add_argument("--calls", type=int, default=20)
    args = p.parse_args()

    official = os.path.abspath(args.official_dir)
    bro = args.algo == "BRO"
    if not bro:
        # DAC's networks/common.py unpacks `variables.pop('params')` as
        # flax's FrozenDict does; BRO's code expects the plain dict
        # (scripts/official/run.sh sets the same).
        os.environ["FLAX_RETURN_FROZENDICT"] = "true"
    marker = "jaxrl/bro" if bro else "jaxrl/agents/dac"
    if not os.path.isdir(os.path.join(official, marker)):
        p.error(f"--official-dir {official} has no {marker}: not a checkout for --algo {args.algo}")
    if args.updates < 1 or args.calls < 1:
        p.error("--updates and --calls must be at least 1")
    sys.path.insert(0, official)
    import importlib.util

    import jax
    import numpy as np

    def config(name):
        spec = importlib.util.spec_from_file_location("cfg", os.path.join(official, "configs", name))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return dict(module.get_config())

    u, rng = args.updates, np.random.default_rng(0)
    obs0 = np.zeros((1, args.obs), np.float32)
    act0 = np.zeros((1, args.action), np.float32)
    if bro:
        from jaxrl.bro.bro_learner import BRO
        from jaxrl.replay_buffer import Batch

        kwargs = config("bro_default.py")
        # train_parallel.py's flags: --updates_per_step and --distributional (True).
        agent = BRO(0, obs0, act0, num_seeds=1, updates_per_step=u, distributional=True, **kwargs)
        batch_size = 128
    else:
        from jaxrl.agents import DACLearner, SACLearner
        from jaxrl.datasets.dataset import Batch

        kwargs = config("sac_default.py")
        kwargs.pop("algo")
        if args.algo == "DAC":
            # train_parallel.py's flag defaults, passed to DACLearner as it does.
            kwargs.update(copy_interval=125000, init_copy=25000, beta_lb=1.0, std_multiplier=1.25,
                          target_kl=0.5, adjustment_lr=0.00003, adjustment_beta=0.5)
            agent = DACLearner(0, obs0, act0, num_seeds=1, **kwargs)
        else:
            agent = SACLearner(0, obs0, act0, num_seeds=1, **kwargs)
        batch_size = 256

    shape = (1, u, batch_size)
    fields = dict(
        observations=rng.normal(size=shape + (args.obs,)).astype(np.float32),
        actions=rng.uniform(-1, 1, size=shape + (args.action,)).astype(np.float32),
        rewards=rng.normal(size=shape).astype(np.float32),
        masks=np.ones(shape, np.float32),
        next_observations=rng.normal(size=shape + (args.obs,)).astype(np.float32),
    )
    if bro:
        fields["dones"] = np.zeros(shape, np.float32)
    batch = Batch(**fields)

    def call():
        # Step 1: neither DAC's pi_o re-draw (every 25,000) nor BRO's resets fire.
        if bro:
            agent.update(batch, u, 1)
        else:
            agent.update(batch, 1, num_updates=u)
        jax.block_until_ready(agent.critic.params)

    # Two calls compile: the learner's step counter starts as a Python int
    # and comes back from the first call as an array, a new signature.
    for i in range(2):
        t0 = time.time()
        call()
        print(f"call {i + 1} (compiles): {time.time() - t0:.1f} s", flush=True)
    t0 = time.time()
    for _ in range(args.calls):
        call()
    per_step = (time.time() - t0) / (args.calls * u)
    print(f"{per_step * 1e3:.2f} ms per {args.algo} gradient step (official, obs {args.obs}, "
          f"action {args.action}, batch {batch_size}, {args.calls} calls of {u})")


if __name__ == "__main__":
    main()
