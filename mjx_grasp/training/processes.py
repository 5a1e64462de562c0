"""What the processes of one run (jax.distributed, one per host) agree on between epochs.

Every function here is a collective when there are several processes: all of them call it at
the same point (compat.brax_ppo_on_every_process puts them there); with one process it only
returns its own values.
"""

from __future__ import annotations

from typing import Mapping

import jax
import numpy as np

#: A process's seed is the run's seed plus this times its index: its own envs, exploration and
#: evaluation episodes (the initial params are the first process's, see ppo.train).
SEED_STRIDE = 1_000_003


def several() -> bool:
    return jax.process_count() > 1


def seed(run_seed: int) -> int:
    return run_seed + SEED_STRIDE * jax.process_index()


class ProcessLost(RuntimeError):
    """A collective with the other processes failed: one of them stopped (killed, crashed, its
    host gone). The message is one line."""


def gather(values) -> np.ndarray:
    """Every process's `values` (a 1-D array), stacked: shape (processes, len(values))."""
    values = np.atleast_1d(np.asarray(values))
    if not several():
        return values[None]
    from jax.experimental import multihost_utils

    try:
        return np.asarray(multihost_utils.process_allgather(values))
    except Exception as err:  # gloo's ValueError, XLA's runtime error: the same fault
        raise lost(err) from None


def lost(err: BaseException) -> ProcessLost:
    first = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
    return ProcessLost(f"a collective with the other processes failed (did one stop?): {first}")


def any_of(*flags: bool) -> tuple[bool, ...]:
    """For each flag, whether it is set on any process."""
    return tuple(bool(f) for f in gather(np.array(flags, np.int32)).max(axis=0))


def mean_of(metrics: Mapping[str, float], prefix: str) -> dict[str, float]:
    """`metrics` with the values under `prefix` averaged over the processes (each process
    evaluates its own episodes; every process has the same names)."""
    names = sorted(k for k in metrics if k.startswith(prefix))
    if not several() or not names:
        return dict(metrics)
    means = gather(np.array([float(metrics[k]) for k in names], np.float32)).mean(axis=0)
    return {**metrics, **{k: float(v) for k, v in zip(names, means)}}


def same_everywhere(digest: str) -> bool:
    """Whether every process holds the same hex digest (of its params, say)."""
    rows = gather(np.frombuffer(bytes.fromhex(digest), np.uint8))
    return bool((rows == rows[0]).all())
