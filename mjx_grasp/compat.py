"""Keeping brax 0.14.2 working (and compiling once) on jax >= 0.10.

brax 0.14.2's PPO trainer calls `jax.device_put_replicated`, which jax 0.10 removed (brax#671; the
upstream fix is unreleased). `patch_brax()` provides it: the same result (a leading axis of len(devices), one
copy per device) that `jax.pmap`, which brax still uses, consumes. On a jax that still has the function nothing changes.

It also swaps in `OnceCompiledEvaluator` for Brax's evaluator, whose evaluation program compiled
twice (see there).
"""

from __future__ import annotations

import jax
import numpy as np


def device_put_replicated(x, devices):
    """Replicate every leaf of `x` onto `devices`, stacked along a new leading axis.

    The copies go through an identity `jax.pmap`, so they carry exactly the sharding and (strong)
    dtypes of pmap's own outputs: Brax's jitted programs then see the same input types on the first
    call as on every later one, and compile once instead of twice.
    """
    devices = list(devices)
    # Committed to the devices (as pmap's outputs are), with concrete dtypes (no weak types).
    sharding = jax.sharding.NamedSharding(
        jax.sharding.Mesh(np.array(devices), ("i",)), jax.sharding.PartitionSpec("i")
    )
    stacked = jax.tree.map(
        lambda leaf: jax.device_put(np.stack([np.asarray(leaf)] * len(devices)), sharding), x
    )
    # "i" is the axis name of brax's PPO pmap: the sharding's mesh carries it, and a mismatch
    # is a new input type.
    return jax.pmap(lambda tree: tree, axis_name="i", devices=devices)(stacked)


def _once_compiled_evaluator():
    from brax import envs
    from brax.training import acting

    class OnceCompiledEvaluator(acting.Evaluator):
        """Brax's evaluator (`run_evaluation` is Brax's), with an evaluation that compiles once.

        Brax hands each evaluation the previous one's final state, donated so XLA may reuse its
        memory, though the program never reads it (it resets the envs itself). On jax >= 0.10 the
        first state (from a jitted reset) and the later ones (an unroll's output) differ in their
        sharding type, so the evaluation, a scan over a whole episode, compiled a second time: on
        CPU 19 s of a tiny run's 69 s of compiling. Here the unused state is not passed at all, and
        the reset that made it is not compiled either.
        """

        compiles_once = True  # patch_brax's mark that it is in place

        def __init__(self, eval_env, eval_policy_fn, num_eval_envs: int, episode_length: int,
                     action_repeat: int, key):
            self._key = key
            self._eval_walltime = 0.0
            self._steps_per_unroll = episode_length * num_eval_envs
            eval_env = envs.training.EvalWrapper(eval_env)

            @jax.jit
            def evaluate(policy_params, key):
                first = eval_env.reset(jax.random.split(key, num_eval_envs))
                final, _ = acting.generate_unroll(eval_env, first, eval_policy_fn(policy_params),
                                                  key, unroll_length=episode_length // action_repeat)
                return final

            self._eval_state_to_donate = None
            self._generate_eval_unroll = lambda _unused_state, policy_params, key: evaluate(
                policy_params, key)

    return OnceCompiledEvaluator


def patch_brax() -> bool:
    """Patch Brax for this jax; True if the missing jax function had to be installed."""
    from brax.training import acting

    if not getattr(acting.Evaluator, "compiles_once", False):
        acting.Evaluator = _once_compiled_evaluator()
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True
