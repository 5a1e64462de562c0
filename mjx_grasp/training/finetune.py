"""Where a fine-tune starts: another run's checkpoint or a policy file, as Brax's params."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mjx_grasp import task
from mjx_grasp.policy_file import NumpyPolicy, PolicyFileError, brax_layers, with_constant_std
from mjx_grasp.training.config import ConfigError, PPOConfig
from mjx_grasp.training.rundir import load_params


#: What a policy file's normaliser statistics count as unless --init_normaliser_count says.
FILE_NORMALISER_COUNT = 1_000_000


def normaliser_counted_as(state, n: int):
    """Brax's running statistics `state` with its mean and std kept, as if from n observations."""
    import jax.numpy as jnp
    from brax.training import types as brax_types

    if isinstance(state.count, brax_types.UInt64):
        count = brax_types.UInt64(hi=jnp.asarray(n >> 32, jnp.asarray(state.count.hi).dtype),
                                  lo=jnp.asarray(n & 0xFFFFFFFF, jnp.asarray(state.count.lo).dtype))
    else:
        count = jnp.asarray(n, jnp.asarray(state.count).dtype)
    # Welford's sum of squared deviations, which with the count gives back the std
    return state.replace(count=count, summed_variance=jnp.asarray(state.std) ** 2 * float(n))


def checkpoint_params(path: str | Path, ppo: PPOConfig):
    """(normaliser state, policy params, value params) of a Brax checkpoint to fine-tune from, its
    normaliser counted as ppo.init_normaliser_count observations and its policy's std set to
    ppo.init_policy_std (each when set)."""
    (normaliser, policy, value, *_), _ = load_params(path)
    if ppo.init_normaliser_count is not None:
        normaliser = normaliser_counted_as(normaliser, ppo.init_normaliser_count)
    if ppo.init_policy_std is not None:
        policy = brax_policy(*with_constant_std(*brax_layers(policy), ppo.init_policy_std))
    return normaliser, policy, value


def brax_policy(kernels, biases) -> dict[str, Any]:
    """Brax policy params {"params": {"hidden_i": {kernel, bias}}} from the layers, first layer
    first (policy_file.brax_layers' inverse)."""
    import jax.numpy as jnp

    return {"params": {f"hidden_{i}": {"kernel": jnp.asarray(k), "bias": jnp.asarray(b)}
                       for i, (k, b) in enumerate(zip(kernels, biases))}}


def policy_file_params(path: str | Path, ppo: PPOConfig):
    """(normaliser state, policy params) in Brax's structures from a policy file, to start PPO
    from (e.g. from `train.py imitate`). ConfigError (one line) if the file does not fit `ppo`'s
    policy network. The normaliser's running sums are set so that Brax's std is the file's."""
    import jax.numpy as jnp
    from brax.training.acme import running_statistics, specs

    try:
        policy = NumpyPolicy.load(path)
        policy.check_task(task.OBSERVATION_SIZE, task.ACTION_SIZE)
    except PolicyFileError as err:
        raise ConfigError(str(err)) from None
    hidden = tuple(k.shape[1] for k in policy.kernels[:-1])
    if hidden != tuple(ppo.policy_hidden_layer_sizes) or policy.activation != "relu":
        raise ConfigError(f"{path}: its network ({policy.activation}, hidden {list(hidden)}) is not "
                          f"the run's (relu, --policy_hidden_layer_sizes "
                          f"{','.join(map(str, ppo.policy_hidden_layer_sizes))})")
    state = running_statistics.init_state(specs.Array((task.OBSERVATION_SIZE,), jnp.float32))
    state = state.replace(mean=jnp.asarray(policy.obs_mean), std=jnp.asarray(policy.obs_std))
    state = normaliser_counted_as(state, ppo.init_normaliser_count or FILE_NORMALISER_COUNT)
    kernels, biases = policy.kernels, policy.biases
    if ppo.init_policy_std is not None:
        kernels, biases = with_constant_std(kernels, biases, ppo.init_policy_std)
    return state, brax_policy(kernels, biases)

