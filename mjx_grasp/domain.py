"""Domain randomisation of the objects in MJX training: per-env sizes, masses and grip friction.

`randomization_fn` returns what Brax's `ppo.train(randomization_fn=...)` takes: a function of the
env's MJX model and a batch of keys giving a model whose object fields carry a leading env axis,
and the `in_axes` tree saying which fields do. Brax draws once per env at the start of a run, so
every training env keeps its own objects for the whole run; the evaluation envs get their own
draws the same way. The nominal task is untouched while `DomainConfig` is at its defaults.
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_grasp import scene
from mjx_grasp.config import DomainConfig

#: The model fields a draw changes; every other field is shared by all envs (in_axes None).
RANDOMIZED_FIELDS = ("geom_size", "geom_pos", "geom_rbound", "geom_aabb", "geom_friction",
                     "body_mass", "body_subtreemass", "body_inertia", "body_ipos", "qpos0")


def is_active(cfg: DomainConfig) -> bool:
    """Whether `cfg` changes anything (its defaults keep each object as its file describes it)."""
    return cfg.object_scale != (1.0, 1.0) or cfg.object_mass != (0.0, 0.0) or \
        cfg.object_friction != (0.0, 0.0)


def object_geoms(mj_model: mujoco.MjModel, ids: scene.SceneIds) -> list[np.ndarray]:
    """Each object's geom ids, in the scene's object order."""
    return [np.flatnonzero(mj_model.geom_bodyid == b) for b in ids.object_bodies]


def draw(model: mjx.Model, rng: jax.Array, cfg: DomainConfig, geoms: list[np.ndarray],
         ids: scene.SceneIds, pads: np.ndarray) -> dict[str, jax.Array]:
    """One env's RANDOMIZED_FIELDS: every object scaled, weighed and given its friction by draws from `cfg`.

    Scale s: the object's geom sizes, offsets and bounds, its centre of mass offset and its rest
    height (qpos0 z: where a reset puts it) times s; inertia times s^2 and the mass ratio. Mass:
    the body's, drawn in kg (its own where the range is (0, 0)). Friction: the sliding friction of
    the object's geoms and of the finger pads, so that a pad-object contact (MuJoCo takes the
    larger of the two geoms' friction) has exactly the drawn value.
    """
    fields = {name: getattr(model, name) for name in RANDOMIZED_FIELDS}
    k_friction, *k_objects = jax.random.split(rng, 1 + len(geoms))
    for k, (key, g) in enumerate(zip(k_objects, geoms)):
        k_scale, k_mass = jax.random.split(key)
        body, adr = int(ids.object_bodies[k]), int(ids.object_qpos_adr + 7 * k)
        s = jax.random.uniform(k_scale, (), minval=cfg.object_scale[0], maxval=cfg.object_scale[1])
        mass0 = fields["body_mass"][body]
        mass = mass0 if cfg.object_mass == (0.0, 0.0) else jax.random.uniform(
            k_mass, (), minval=cfg.object_mass[0], maxval=cfg.object_mass[1])
        for name in ("geom_size", "geom_pos", "geom_rbound", "geom_aabb"):
            fields[name] = fields[name].at[g].multiply(s)
        fields["body_ipos"] = fields["body_ipos"].at[body].multiply(s)
        fields["body_inertia"] = fields["body_inertia"].at[body].multiply(s * s * mass / mass0)
        fields["body_mass"] = fields["body_mass"].at[body].set(mass)
        # a free body is its own subtree; the world's holds everything
        fields["body_subtreemass"] = fields["body_subtreemass"].at[body].set(mass).at[0].add(
            mass - mass0)
        fields["qpos0"] = fields["qpos0"].at[adr + 2].multiply(s)
    if cfg.object_friction != (0.0, 0.0):
        f = jax.random.uniform(k_friction, (), minval=cfg.object_friction[0],
                               maxval=cfg.object_friction[1])
        gripped = np.concatenate([*geoms, pads])
        fields["geom_friction"] = fields["geom_friction"].at[gripped, 0].set(f)
    return fields


def randomization_fn(mj_model: mujoco.MjModel, ids: scene.SceneIds, cfg: DomainConfig):
    """Brax's randomization_fn for this scene and `cfg`: (model, rng (B, 2)) -> (batched model,
    in_axes)."""
    geoms = object_geoms(mj_model, ids)
    pads = np.array([mj_model.geom(name).id for name in scene.FINGER_PADS])

    def randomize(model: mjx.Model, rng: jax.Array):
        # only the drawn fields get an env axis; the rest of the model stays one copy
        fields = jax.vmap(lambda key: draw(model, key, cfg, geoms, ids, pads))(rng)
        in_axes = jax.tree.map(lambda _: None, model).tree_replace(
            {name: 0 for name in RANDOMIZED_FIELDS})
        return model.tree_replace(fields), in_axes

    return randomize
