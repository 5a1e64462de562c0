"""Domain randomisation of the objects (mjx_grasp.domain): the drawn models and their physics."""

import functools

import jax
import jax.numpy as jp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training
from mujoco import mjx

from mjx_grasp import domain, scene
from mjx_grasp.config import DomainConfig, check_ranges, default_config, override
from mjx_grasp.env import PandaLift


def drawn_models(env, cfg, count, seed=0):
    fn = domain.randomization_fn(env.mj_model, env.ids, cfg)
    return fn(env.mjx_model, jax.random.split(jax.random.PRNGKey(seed), count))


def test_a_cube_scaled_by_two_thirds_and_weighed_50_g_is_the_small_cube():
    """The 6 cm, 100 g cube at scale 2/3 and 50 g is the Table I 4 cm cube: the same sizes,
    bounds, mass, inertia and rest height as the small cube's own file gives."""
    env = PandaLift()
    cfg = DomainConfig(object_scale=(2 / 3, 2 / 3), object_mass=(0.05, 0.05))
    model, in_axes = drawn_models(env, cfg, 2)
    small = mjx.put_model(scene.load_model("small_cube"))
    g, b = env.ids.object_body, env.mj_model.geom("object_object_geom").id
    for k in range(2):
        np.testing.assert_allclose(model.geom_size[k, b], small.geom_size[b], rtol=1e-5)
        np.testing.assert_allclose(model.geom_rbound[k, b], small.geom_rbound[b], rtol=1e-5)
        np.testing.assert_allclose(model.body_mass[k, g], small.body_mass[g], rtol=1e-5)
        np.testing.assert_allclose(model.body_inertia[k, g], small.body_inertia[g], rtol=1e-5)
        np.testing.assert_allclose(model.qpos0[k, 9:16], small.qpos0[9:16], atol=1e-6)
    assert in_axes.geom_size == 0 and in_axes.body_mass == 0 and in_axes.actuator_gear is None
    assert model.actuator_gear.shape == env.mjx_model.actuator_gear.shape  # one shared copy


def test_friction_draws_set_the_object_and_pads_and_stay_in_range():
    env = PandaLift()
    model, _ = drawn_models(env, DomainConfig(object_friction=(0.5, 1.2)), 16)
    pads = [env.mj_model.geom(n).id for n in scene.FINGER_PADS]
    obj = env.mj_model.geom("object_object_geom").id
    f = np.asarray(model.geom_friction[:, obj, 0])
    assert np.all((f >= 0.5) & (f <= 1.2)) and f.std() > 0.05  # drawn, not fixed
    for pad in pads:
        np.testing.assert_array_equal(model.geom_friction[:, pad, 0], f)
    table = env.mj_model.geom("table").id
    np.testing.assert_array_equal(model.geom_friction[:, table],
                                  np.broadcast_to(env.mjx_model.geom_friction[table], (16, 3)))


def test_scaled_objects_start_and_rest_on_the_table_in_brax_randomisation_wrapper():
    """Through Brax's own wrapper, as training uses it: each env's object starts at its scaled
    rest height and stays there (no sinking into the table, no jump) under zero actions."""
    env = PandaLift(override(default_config(), {"episode_length": 10}))
    cfg = DomainConfig(object_scale=(0.6, 1.4), object_mass=(0.04, 0.4))
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    fn = functools.partial(domain.randomization_fn(env.mj_model, env.ids, cfg), rng=keys)
    wrapped = brax_training.wrap(env, episode_length=10, randomization_fn=fn)
    scale = np.asarray(wrapped._sys_v.geom_size[:, env.mj_model.geom("object_object_geom").id, 0]
                       ) / 0.03

    @jax.jit
    def run(rng):
        state = wrapped.reset(jax.random.split(rng, 3))
        start = state.pipeline_state.xpos[:, env.ids.object_body]
        state = jax.lax.fori_loop(0, 8, lambda _, s: wrapped.step(s, jp.zeros((3, 8))), state)
        return start, state.pipeline_state.xpos[:, env.ids.object_body]

    start, end = (np.asarray(a) for a in run(jax.random.PRNGKey(0)))
    np.testing.assert_allclose(start[:, 2], 0.03 * scale, rtol=1e-5)
    np.testing.assert_allclose(end, start, atol=1e-3)
    assert scale.min() < 0.95 and scale.max() > 1.05


@pytest.mark.parametrize("field,value", [("object_scale", "0,1"), ("object_scale", "1.2,0.8"),
                                         ("object_mass", "0.1"), ("object_friction", "-1,1")])
def test_randomisation_ranges_that_mean_nothing_are_refused_in_one_line(field, value):
    with pytest.raises(ValueError, match=f"task.domain.{field} must be two numbers"):
        check_ranges(override(default_config(), {f"domain.{field}": value}))


def test_the_default_changes_nothing():
    assert not domain.is_active(DomainConfig())
    assert domain.is_active(DomainConfig(object_mass=(0.05, 0.1)))
