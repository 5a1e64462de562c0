"""The paper's networks in Brax's PPO: ReLU MLPs, a tanh-squashed Gaussian policy, the
observation normaliser with a floor on its std and a clip."""

from __future__ import annotations

import functools

from mjx_grasp.policy_file import squashed_mean
from mjx_grasp.training.config import PPOConfig


def network_factory(ppo: PPOConfig):
    """Brax's PPO networks with the paper's shapes: ReLU MLPs, a tanh-squashed Gaussian whose mean
    and standard deviation are the policy's 2 x 8 outputs."""
    from brax.training.agents.ppo import networks as ppo_networks
    from flax import linen

    make = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(ppo.policy_hidden_layer_sizes),
        value_hidden_layer_sizes=tuple(ppo.value_hidden_layer_sizes),
        activation=linen.relu,
        distribution_type="tanh_normal",
    )

    def make_networks(observation_size, action_size, **kwargs):
        if ppo.normalize_observations and "preprocess_observations_fn" in kwargs:
            kwargs["preprocess_observations_fn"] = functools.partial(
                normalize_with_floor, std_floor=ppo.obs_std_floor, clip=ppo.obs_clip)
        nets = make(observation_size, action_size, **kwargs)
        if ppo.eval_action_rule != "tanh_mean":
            nets = nets.replace(
                parametric_action_distribution=_squashed_mean_distribution(action_size))
        return nets

    return make_networks


def normalize_with_floor(obs, normaliser, std_floor: float = 0.0, clip: float | None = None):
    """(..., 46) observations -> (obs - mean) / max(std, std_floor), clipped to +-clip: Brax's
    running-statistics normalisation with a least std. The policy file stores max(std, std_floor)
    as its std and the clip in its metadata, so that replay sees the same inputs."""
    import jax.numpy as jnp
    from brax.training.acme import running_statistics

    floored = normaliser.replace(std=jnp.maximum(normaliser.std, std_floor))
    return running_statistics.normalize(obs, floored, max_abs_value=clip)


def _squashed_mean_distribution(action_size: int):
    """Brax's tanh-squashed Gaussian whose mode() (what deterministic inference and evaluation
    use) is the distribution's mean, computed as policy_file.NumpyPolicy does."""
    import jax.numpy as jnp
    from brax.training import distribution

    class SquashedMeanTanhNormal(distribution.NormalTanhDistribution):
        def mode(self, parameters):
            gaussian = self.create_dist(parameters)
            return squashed_mean(gaussian.loc, gaussian.scale, jnp)

    return SquashedMeanTanhNormal(event_size=action_size)

