"""How well a checkpoint's value network predicts the discounted return of its own policy.

  XLA_FLAGS=--xla_cpu_use_fusion_emitters=false PYTHONPATH=. \
    python benchmarks/value_fit.py RUN_DIR [CHECKPOINT] [--envs 16] [--seed 7]

Runs the checkpoint's sampled (training) policy for one episode of RUN_DIR's task in MJX on
--envs envs and compares, by 100-step slices of the episode, the value network's V(s_t) with the
return G_t = sum_k discount^k r_(t+k) that followed (bootstrapped with V at the episode's end,
as Brax's GAE treats the time limit; zero after the object leaves the table). Prints one line a
slice: mean V, mean G, mean and mean absolute V - G, their correlation, mean reward a step.
A diagnostic for fine-tunes (docs/experiments.md): is the value network they start from accurate?
"""

from mjx_grasp import runtime

runtime.configure()

import argparse

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="the run directory whose task and PPO config to use")
    parser.add_argument("checkpoint", nargs="?", help="checkpoint (default: the run's newest)")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()

    import jax
    import jax.numpy as jp

    from mjx_grasp import compat, training
    from mjx_grasp.env import PandaLift

    compat.patch_brax()
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import networks as ppo_networks

    config, _ = training.load_run_config(args.run_dir)
    (normaliser, policy, value, *_), path = training.load_params(args.checkpoint or args.run_dir)
    env = PandaLift(config.task)
    nets = training.network_factory(config.ppo)(
        env.observation_size, env.action_size,
        preprocess_observations_fn=running_statistics.normalize)
    act = ppo_networks.make_inference_fn(nets)((normaliser, policy), deterministic=False)
    steps, envs, discount = config.task.episode_length, args.envs, config.ppo.discounting

    def value_of(obs):
        return nets.value_network.apply(normaliser, value, obs)

    @jax.jit
    def episode(key):
        keys = jax.random.split(key, envs + 1)
        first = jax.vmap(env.reset)(keys[1:])

        def step(carry, _):
            state, key, alive = carry
            key, sub = jax.random.split(key)
            action, _ = act(state.obs, sub)
            after = jax.vmap(env.step)(state, action)
            return (after, key, alive * (1 - after.done)), (value_of(state.obs), after.reward, alive)

        (last, _, _), (v, r, alive) = jax.lax.scan(step, (first, keys[0], jp.ones(envs)), None,
                                                   steps)
        return v, r, alive, value_of(last.obs)

    v, r, alive, v_end = map(np.asarray, episode(jax.random.PRNGKey(args.seed)))
    returns = np.zeros_like(r)
    following = v_end
    for t in range(steps - 1, -1, -1):
        following = alive[t] * (r[t] + discount * following)
        returns[t] = following
    print(f"{path} (discount {discount}, {envs} sampled episodes, reward {(r * alive).sum(0).mean():.0f})")
    for start in range(0, steps, 100):
        part = slice(start, min(start + 100, steps))
        kept = alive[part] > 0
        vs, gs = v[part][kept], returns[part][kept]
        print(f"steps {start:3d}-{part.stop:3d}: V {vs.mean():7.1f}  G {gs.mean():7.1f}  "
              f"V-G {np.mean(vs - gs):7.1f}  |V-G| {np.mean(np.abs(vs - gs)):6.1f}  "
              f"corr {np.corrcoef(vs, gs)[0, 1]:.2f}  reward/step {r[part][kept].mean():.2f}")


if __name__ == "__main__":
    main()
