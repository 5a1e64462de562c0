"""Keeping brax 0.14.2 working on jax >= 0.10.

brax 0.14.2's PPO trainer calls `jax.device_put_replicated`, which jax 0.10 removed (brax#671; the
upstream fix is unreleased). `patch_brax()` provides it: the same result (a leading axis of len(devices), one
copy per device) that `jax.pmap`, which brax still uses, consumes. On a jax that still has the function nothing changes.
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


def patch_brax() -> bool:
    """Install the missing jax function if needed; True if it was installed."""
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True
