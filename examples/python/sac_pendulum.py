"""A SAC-style training loop in plain Python and numpy over dac_rs: the
environment is dac_rs.make, the networks and their updates a dac_rs.Agent;
the replay buffer dac_rs.ReplayBuffer (the ring `dac train` uses); the
schedule and the evaluation are the numpy below (the shape of a CleanRL
script). `dac train` runs the same loop in Rust
(docs/python.md compares the two). Prints each evaluation; returns the
list of evaluation returns.

    python examples/python/sac_pendulum.py --steps 20000
    python examples/python/sac_pendulum.py --task pendulum --action-repeat 1 --steps 10000
"""

import argparse
from typing import Optional
import time

import numpy as np

import dac_rs


def evaluate(agent: dac_rs.Agent, task: str, action_repeat: int, episodes: int, seed: int) -> float:
    """Mean return of the deterministic policy over `episodes` episodes."""
    env = dac_rs.make(task, seed=seed, action_repeat=action_repeat)
    returns = []
    for _ in range(episodes):
        obs, _ = env.reset()
        done, total = False, 0.0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def main(argv: Optional[list[str]] = None) -> list[float]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="pendulum-swingup")
    p.add_argument("--algo", default="sac", help="any of dac_rs.algorithms()")
    p.add_argument("--steps", type=int, default=20000, help="agent steps")
    p.add_argument("--initial-steps", type=int, default=2000, help="random actions first")
    p.add_argument("--action-repeat", type=int, default=2)
    p.add_argument("--hidden", type=int, default=256, help="width of the two hidden layers")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    env = dac_rs.make(args.task, seed=args.seed, action_repeat=args.action_repeat)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    hidden = [args.hidden, args.hidden]
    agent = dac_rs.Agent(
        args.algo, obs_dim, act_dim, seed=args.seed,
        config={args.algo: {"common": {
            "actor_hidden": hidden, "critic_hidden": hidden, "batch_size": args.batch_size,
        }}},
    )
    rng = np.random.default_rng(args.seed)

    n = args.steps
    buffer = dac_rs.ReplayBuffer(obs_dim, act_dim, capacity=n, seed=args.seed)

    obs, _ = env.reset(seed=args.seed)
    evals: list[float] = []
    episode_return, start = 0.0, time.perf_counter()
    for step in range(1, n + 1):
        if step <= args.initial_steps:
            action = rng.uniform(-1.0, 1.0, act_dim).astype(np.float32)
        else:
            action = agent.explore(obs)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated)
        agent.on_agent_step(step)
        episode_return += reward
        obs = next_obs
        if terminated or truncated:
            agent.on_episode_end(episode_return)
            obs, _ = env.reset()
            episode_return = 0.0

        if step > args.initial_steps:
            agent.update(buffer.sample(agent.batch_size))

        if step % args.eval_every == 0:
            evals.append(evaluate(agent, args.task, args.action_repeat, args.eval_episodes, args.seed + 1))
            rate = step / (time.perf_counter() - start)
            print(f"step {step:>7}  eval return {evals[-1]:8.1f}  ({rate:.0f} steps/s)", flush=True)
    print(f"best eval return {max(evals, default=float('nan')):.1f}")
    return evals


if __name__ == "__main__":
    main()
