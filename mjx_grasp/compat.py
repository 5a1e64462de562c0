"""Keeping brax 0.14.2 working (and compiling once) on jax >= 0.10.

brax 0.14.2's PPO trainer calls `jax.device_put_replicated`, which jax 0.10 removed (brax#671; the
upstream fix is unreleased). `patch_brax()` provides it: the same result (a leading axis of len(devices), one
copy per device) that `jax.pmap`, which brax still uses, consumes. On a jax that still has the function nothing changes.

It also swaps in `OnceCompiledEvaluator` for Brax's evaluator, whose evaluation program compiled
twice (see there) and, inside `first_evaluation_in_background`, leaves the epoch's compile
waiting for nothing; with `brax_ppo_on_every_process` several processes (jax.distributed) take the
same steps between epochs.
"""

from __future__ import annotations

import contextlib
import threading
import types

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


class PendingEvaluation(dict):
    """An evaluation running in a thread of its own. Brax hands it to progress_fn as it would
    the metrics (it is an empty dict until then); result() waits for them."""

    def __init__(self, evaluate):
        super().__init__()
        self._out: dict = {}
        self._thread = threading.Thread(target=self._run, args=(evaluate,), daemon=True,
                                        name="first-evaluation")
        self._thread.start()

    def _run(self, evaluate) -> None:
        try:
            self._out["metrics"] = evaluate()
        except BaseException as err:  # raised again where the metrics are asked for
            self._out["error"] = err

    def result(self) -> dict:
        self._thread.join()
        if "error" in self._out:
            raise self._out["error"]
        return self._out["metrics"]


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

            def unroll(policy_params, key, first):
                final, _ = acting.generate_unroll(eval_env, first, eval_policy_fn(policy_params),
                                                  key, unroll_length=episode_length // action_repeat)
                return final.info["eval_metrics"]  # all that run_evaluation reads

            # Under one-device pmaps over the epoch's axis name "i", with the envs' first state
            # an input as the epoch's states are, the env's start and step have the types they
            # have in Brax's one-device training reset and epoch (pmaps too), and their traces
            # made there are reused (env.py).
            one = jax.local_devices()[:1]
            reset_on_one_device = jax.pmap(eval_env.reset, axis_name="i", devices=one)
            on_one_device = jax.pmap(unroll, axis_name="i", devices=one)

            @jax.jit
            def evaluate(policy_params, key):
                first = reset_on_one_device(jax.random.split(key, num_eval_envs)[None])
                blocks = jax.tree.map(lambda x: x[None], (policy_params, key))
                return jax.tree.map(lambda x: x[0], on_one_device(*blocks, first))

            self._eval_state_to_donate = None
            self._generate_eval_unroll = lambda _unused_state, policy_params, key: (
                types.SimpleNamespace(info={"eval_metrics": evaluate(policy_params, key)}))
            self._evaluate = evaluate
            self._pending: PendingEvaluation | None = None
            self._in_background = _first_in_background

        def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
            """Brax's; the first one as a PendingEvaluation where this evaluator was made inside
            first_evaluation_in_background. Each call waits for the one before (its key split)."""
            evaluate = super().run_evaluation
            if self._in_background:
                self._in_background = False
                # Traced here, before the epoch is: their traces of the env's step are then one
                # (env.py), and the thread finds this one in JAX's caches.
                self._evaluate.lower(policy_params, self._key)
                self._pending = PendingEvaluation(
                    lambda: evaluate(policy_params, training_metrics, aggregate_episodes))
                return self._pending
            if self._pending is not None:
                self._pending.result()
                self._pending = None
            return evaluate(policy_params, training_metrics, aggregate_episodes)

    return OnceCompiledEvaluator


_first_in_background = False


@contextlib.contextmanager
def first_evaluation_in_background(enabled: bool = True):
    """Evaluators made inside this block (Brax makes one per train()) run their first
    evaluation, which Brax runs before the first epoch, in a thread of their own: its program
    then compiles while the training epoch's does, instead of before it."""
    global _first_in_background
    before, _first_in_background = _first_in_background, enabled
    try:
        yield
    finally:
        _first_in_background = before


def patch_brax() -> bool:
    """Patch Brax for this jax; True if the missing jax function had to be installed."""
    from brax.training import acting

    if not getattr(acting.Evaluator, "compiles_once", False):
        acting.Evaluator = _once_compiled_evaluator()
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True


class _FirstProcessView:
    """The jax module as Brax's PPO loop sees it inside `brax_ppo_on_every_process`."""

    def __init__(self, real):
        self._real = real

    def __getattr__(self, name):
        return getattr(self._real, name)

    @staticmethod
    def process_index() -> int:
        return 0


@contextlib.contextmanager
def brax_ppo_on_every_process():
    """Brax's PPO loop (0.14.2) evaluates, calls policy_params_fn and saves checkpoints on
    process 0 alone, while the other processes go on to the next epoch and wait for it in the
    first collective, longer than gloo's CPU collectives allow (30 s), and they can neither be
    stopped at a target nor join orbax's save. Inside this block the loop takes process 0's
    path on every process, so all of them evaluate, call back and save between the same two
    epochs. Its process index serves only that and one seed (`jax.random.fold_in(key, index)`),
    so the caller gives each process its own seed and the same initial params."""
    from brax.training.agents.ppo import train as ppo_train

    real = ppo_train.jax
    ppo_train.jax = _FirstProcessView(real)
    try:
        yield
    finally:
        ppo_train.jax = real
