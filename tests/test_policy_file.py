"""The policy file: NumpyPolicy equals Brax's deterministic inference; the format is checked."""

import jax
import numpy as np
import pytest

from mjx_grasp import policy_file, task, training
from mjx_grasp.config import default_config
from mjx_grasp.policy_file import NumpyPolicy, PolicyFileError


def _random_brax_params(seed=0):
    """Brax PPO params of the paper's networks, randomly initialised, with a non-trivial normaliser."""
    from brax.training.acme import running_statistics, specs

    factory = training.network_factory(training.PPOConfig())
    nets = factory(task.OBSERVATION_SIZE, task.ACTION_SIZE,
                   preprocess_observations_fn=running_statistics.normalize)
    key_policy, key_value = jax.random.split(jax.random.PRNGKey(seed))
    norm = running_statistics.init_state(specs.Array((task.OBSERVATION_SIZE,), np.float32))
    rng = np.random.default_rng(seed)
    norm = norm.replace(mean=rng.normal(0, 0.5, task.OBSERVATION_SIZE).astype(np.float32),
                        std=rng.uniform(0.2, 3.0, task.OBSERVATION_SIZE).astype(np.float32))
    params = (norm, nets.policy_network.init(key_policy), nets.value_network.init(key_value))
    return nets, params


def test_network_has_the_papers_shapes():
    _, params = _random_brax_params()
    arrays = policy_file.policy_arrays(params)
    assert [arrays[f"kernel_{i}"].shape for i in range(int(arrays["layer_count"]))] == [
        (46, 64), (64, 64), (64, 16)]  # 16 = mean and std of 8 actions
    value = params[2]["params"]
    assert [value[k]["kernel"].shape for k in sorted(value)] == [(46, 128), (128, 1)]


def test_numpy_policy_equals_brax_deterministic_inference(tmp_path):
    from brax.training.agents.ppo import networks as ppo_networks

    nets, params = _random_brax_params(1)
    ppo = training.PPOConfig()
    path = policy_file.export_params(tmp_path / "p.npz", params, default_config(),
                                     obs_std_floor=ppo.obs_std_floor, obs_clip=ppo.obs_clip)
    policy = NumpyPolicy.load(path)
    brax_policy = ppo_networks.make_inference_fn(nets)(params, deterministic=True)
    obs = np.random.default_rng(2).normal(0, 2, (64, task.OBSERVATION_SIZE)).astype(np.float32)
    expected, _ = brax_policy(obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(policy(obs), np.asarray(expected), atol=1e-5)
    # One observation at a time works too, and never leaves [-1, 1].
    np.testing.assert_allclose(policy(obs[3]), np.asarray(expected)[3], atol=1e-5)
    assert np.all(np.abs(policy(obs * 100)) <= 1)


def test_normalisation_has_a_least_std_and_a_clip():
    """The networks see (obs - mean) / max(std, 0.01), clipped to +-10. What has never varied (at
    the fixed start the resting cube's position: std 1e-6) is not blown up when it first does:
    a 5 cm move reads 5, not 50,000; a 20 cm one reads 10 (the clip)."""
    from brax.training.acme import running_statistics, specs

    ppo = training.PPOConfig()
    assert (ppo.obs_std_floor, ppo.obs_clip) == (0.01, 10.0)
    norm = running_statistics.init_state(specs.Array((3,), np.float32))
    norm = norm.replace(mean=np.array([0.5, 0.5, 0.0], np.float32),
                        std=np.array([1e-6, 1e-6, 0.1], np.float32))
    obs = np.array([[0.55, 0.7, -0.3]], np.float32)
    out = training.normalize_with_floor(obs, norm, ppo.obs_std_floor, ppo.obs_clip)
    np.testing.assert_allclose(out, [[5.0, 10.0, -3.0]], rtol=1e-5)
    # Brax's own normalisation (floor 0, no clip) as it was
    np.testing.assert_allclose(training.normalize_with_floor(obs, norm), [[5e4, 2e5, -3.0]],
                               rtol=1e-3)


def test_policy_file_normalises_as_training_did(tmp_path):
    """With stds below the floor and observations beyond the clip, the exported file (its std
    floored, the clip in its metadata) still acts as Brax's inference through the run's networks."""
    from brax.training.agents.ppo import networks as ppo_networks

    ppo = training.PPOConfig()
    nets, params = _random_brax_params(6)
    tiny = np.asarray(params[0].std).copy()
    tiny[task.observation_slices()["object_pos"]] = 1e-6
    params = (params[0].replace(std=tiny), *params[1:])
    path = policy_file.export_params(tmp_path / "p.npz", params, default_config(),
                                     obs_std_floor=ppo.obs_std_floor, obs_clip=ppo.obs_clip)
    policy = NumpyPolicy.load(path)
    assert policy.obs_std.min() >= 0.01 and policy.obs_clip == 10.0
    obs = np.random.default_rng(7).normal(0, 5, (64, task.OBSERVATION_SIZE)).astype(np.float32)
    expected, _ = ppo_networks.make_inference_fn(nets)(params, deterministic=True)(
        obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(policy(obs), np.asarray(expected), atol=1e-5)
    # A file written without them (older files, or obs_std_floor 0) normalises as before.
    plain = NumpyPolicy.load(policy_file.export_params(tmp_path / "q.npz", params, default_config()))
    assert plain.obs_clip is None and plain.obs_std.min() == np.float32(1e-6)


def test_policy_file_records_what_replay_needs(tmp_path):
    _, params = _random_brax_params()
    path = policy_file.export_params(tmp_path / "p.npz", params, default_config(),
                                     training={"env_steps": 123})
    meta = NumpyPolicy.load(path).metadata
    assert meta["observation_layout"]["name"] == task.OBSERVATION_VERSION
    assert sum(n for _, n in meta["observation_layout"]["parts"]) == 46
    assert (meta["sim_dt"], meta["ctrl_dt"]) == (0.002, 0.004)
    assert meta["kv"] == [8.0, 7.0, 6.0, 4.0, 2.0, 0.5, 0.1]
    assert meta["torque_limits"] == [87.0] * 4 + [12.0] * 3
    assert meta["scene"] == "panda_lift.xml" and meta["object"] == "cube"
    assert meta["task_config"]["episode_length"] == 600
    assert meta["training"] == {"env_steps": 123}


def test_replay_needs_no_jax(tmp_path):
    """Loading and running a policy file imports neither jax nor brax."""
    import subprocess
    import sys

    _, params = _random_brax_params()
    path = policy_file.export_params(tmp_path / "p.npz", params, default_config())
    code = (f"import sys; from mjx_grasp.policy_file import NumpyPolicy; from mjx_grasp import evaluation;"
            f"import numpy as np; p = NumpyPolicy.load({str(path)!r}); p(np.zeros(46));"
            f"print(any(m == 'jax' or m.startswith('jax.') or m.startswith('brax') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("content, message", [
    (b"", "not a readable"),
    (b"PK\x03\x04 truncated", "not a readable"),
])
def test_damaged_files_are_refused(tmp_path, content, message):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(PolicyFileError, match=message):
        NumpyPolicy.load(path)


def test_other_npz_files_and_missing_parts_are_refused(tmp_path):
    np.savez(tmp_path / "other.npz", weights=np.zeros(3))
    with pytest.raises(PolicyFileError, match="not an mjx_grasp policy file"):
        NumpyPolicy.load(tmp_path / "other.npz")
    _, params = _random_brax_params()
    arrays = policy_file.policy_arrays(params)
    del arrays["bias_1"]
    policy_file.write(tmp_path / "partial.npz", arrays, "relu", {})
    with pytest.raises(PolicyFileError, match="bias_1 is missing"):
        NumpyPolicy.load(tmp_path / "partial.npz")
    with pytest.raises(PolicyFileError, match="not found"):
        NumpyPolicy.load(tmp_path / "absent.npz")


def test_a_policy_for_another_task_size_is_refused(tmp_path):
    _, params = _random_brax_params()
    arrays = policy_file.policy_arrays(params)
    arrays["kernel_0"], arrays["obs_mean"], arrays["obs_std"] = (
        arrays["kernel_0"][:40], arrays["obs_mean"][:40], arrays["obs_std"][:40])
    policy_file.write(tmp_path / "small.npz", arrays, "relu", {})
    policy = NumpyPolicy.load(tmp_path / "small.npz")
    with pytest.raises(PolicyFileError, match="takes 40 observations"):
        policy.check_task(46, 8)


def test_squashed_mean_rule_is_the_mean_of_the_sampled_action(tmp_path):
    """action_rule "squashed_mean": E[tanh(m + s e)], the action the policy was trained to give on
    average, against Brax's own sampling (200,000 draws: Monte Carlo error below 2e-3 at 1 sigma)."""
    from brax.training.agents.ppo import networks as ppo_networks

    nets, params = _random_brax_params(3)
    ppo = training.PPOConfig()
    policy = NumpyPolicy.load(policy_file.export_params(
        tmp_path / "p.npz", params, default_config(), obs_std_floor=ppo.obs_std_floor,
        obs_clip=ppo.obs_clip))
    assert policy.action_rule == "tanh_mean"  # what a file says nothing about
    squashed = policy.with_action_rule("squashed_mean")
    obs = np.random.default_rng(4).normal(0, 2, (3, task.OBSERVATION_SIZE)).astype(np.float32)
    sample = jax.jit(jax.vmap(lambda k: ppo_networks.make_inference_fn(nets)(params)(obs, k)[0]))
    draws = np.asarray(sample(jax.random.split(jax.random.PRNGKey(5), 200_000)))
    np.testing.assert_allclose(squashed(obs), draws.mean(axis=0), atol=5e-3)
    # Where the Gaussian is wide, the mean action is nearer 0 than tanh of the mean.
    assert np.all(np.abs(squashed(obs)) <= np.abs(policy(obs)) + 1e-6)
    # With a near-zero std the two rules agree: tanh(0.5) = 0.46211716.
    # (One layer of zero weights whose bias is the logits: mean 0.5, raw std -30, so s = 0.001.)
    bias = np.concatenate([np.full(8, 0.5), np.full(8, -30.0)])
    narrow = NumpyPolicy(np.zeros(46), np.ones(46), [np.zeros((46, 16))], [bias], "relu",
                         {"action_rule": "squashed_mean"})
    np.testing.assert_allclose(narrow(obs[0]), np.full(8, 0.46211716), atol=1e-5)
    with pytest.raises(PolicyFileError, match="unknown action rule"):
        policy.with_action_rule("median")
