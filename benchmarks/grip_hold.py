"""Does a held object stay in the hand, in C MuJoCo and in MJX alike? From the same state.

For each object the scripted grasp (CPU twin) closes on it and lifts it LIFT m; from that state
both simulators run the same next HOLD policy steps (the scripted grasp's actions, recorded in C
MuJoCo and replayed open-loop in MJX). Reported per object and contact variant: the pad-object
contacts each simulator makes at the handover state, and how far the object then moves in the
hand (its centre relative to the grip site, mm) and tilts (degrees), in each simulator.

  PYTHONPATH=. python benchmarks/grip_hold.py [--objects cylinder,sphere] [--variants base,torsion]
"""

from __future__ import annotations

from mjx_grasp import runtime

runtime.configure()

import argparse
import json

import mujoco
import numpy as np

from mjx_grasp import scene, task
from mjx_grasp.config import default_config, override
from mjx_grasp.replay import CpuTwin
from mjx_grasp.scripted import ScriptedGrasp

LIFT, HOLD = 0.04, 250


def single_ccd(model):
    """C MuJoCo's convex collisions one point a pair (multi-point is its default; MJX has its own
    routines either way)."""
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD


def torsion(model):
    """Ten times the pads' torsional friction (0.02 -> 0.2 m): resists turning about the pinch."""
    for name in scene.FINGER_PADS:
        model.geom_friction[model.geom(name).id, 1] = 0.2


def soft_pads(model):
    """A wider contact impedance on the pads (solimp 0.9 0.95 5 mm), a deeper, firmer pinch."""
    for name in scene.FINGER_PADS:
        model.geom_solimp[model.geom(name).id] = [0.9, 0.95, 0.005, 0.5, 2]


def solver_100_50(model):
    """MuJoCo's default solver effort (the scene uses 5 iterations, 8 line-search)."""
    model.opt.iterations, model.opt.ls_iterations = 100, 50


def elliptic(model):
    """Elliptic friction cones (the scene's are pyramidal)."""
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC


def grippy_pads(model):
    """Twice the pads' sliding friction (1 -> 2)."""
    for name in scene.FINGER_PADS:
        model.geom_friction[model.geom(name).id, 0] = 2.0


VARIANTS = {"base": lambda m: None, "single_ccd": single_ccd, "torsion": torsion,
            "soft_pads": soft_pads, "solver_100_50": solver_100_50, "elliptic": elliptic,
            "grippy_pads": grippy_pads}


def pad_object_contacts(model, contact_geoms, dists, object_geoms) -> int:
    pads = {model.geom(n).id for n in scene.FINGER_PADS}
    return int(sum(1 for (g1, g2), d in zip(contact_geoms, dists) if d < 0 and (
        (g1 in pads and g2 in object_geoms) or (g2 in pads and g1 in object_geoms))))


def in_hand(rules, data, xp):
    """(object centre relative to the grip site (3,), object tilt rad)."""
    return (np.asarray(rules.object_pos(data, xp)) - np.asarray(rules.grip_pos(data)),
            float(task.tilt(np.asarray(rules.object_quat(data, xp)), np)))


def probe(obj: str, variant: str) -> dict:
    import jax
    import jax.numpy as jp
    from mujoco import mjx

    from mjx_grasp.env import PandaLift

    config = override(default_config(), {"object": obj})
    twin, expert = CpuTwin(config), ScriptedGrasp()
    VARIANTS[variant](twin.model)
    twin.reset(0)
    start_z = float(twin.data.userdata[scene.USERDATA_OBJECT_START_Z])
    for t in range(config.episode_length):
        twin.step(expert(twin))
        if twin.rules.object_pos(twin.data, np)[2] > start_z + LIFT:
            break
    else:
        return {"object": obj, "variant": variant, "lifted": False}
    state = (np.array(twin.data.qpos), np.array(twin.data.qvel), np.array(twin.data.userdata))
    obj_geoms = {i for i in range(twin.model.ngeom) if twin.model.geom_bodyid[i] == twin.ids.object_body}
    found = twin.data.contact
    c_contacts = pad_object_contacts(twin.model, [tuple(g) for g in found.geom], found.dist,
                                     obj_geoms)
    rel0, _ = in_hand(twin.rules, twin.data, np)
    actions = []
    for _ in range(HOLD):
        actions.append(expert(twin))
        twin.step(actions[-1])
    rel_c, tilt_c = in_hand(twin.rules, twin.data, np)

    env = PandaLift(config)
    env.mjx_model = mjx.put_model(twin.model)
    data = env.data_at(*(jp.asarray(a, dtype=jp.float32) for a in state))
    contact = getattr(data, "_impl", data).contact
    geom, dist = np.asarray(contact.geom), np.asarray(contact.dist)
    m_contacts = pad_object_contacts(twin.model, [tuple(g) for g in geom], dist, obj_geoms)

    @jax.jit
    def hold(d, acts):
        final = jax.lax.scan(lambda s, a: (env.step(s, a), None), env.state_of(d), acts)[0]
        return final.pipeline_state

    end = hold(data, jp.asarray(np.stack(actions)))
    rel_m, tilt_m = in_hand(env.rules, end, jp)
    return {"object": obj, "variant": variant, "lifted": True, "lift_step": t,
            "contacts_c": c_contacts, "contacts_mjx": m_contacts,
            "slip_mm_c": float(1e3 * np.linalg.norm(rel_c - rel0)),
            "slip_mm_mjx": float(1e3 * np.linalg.norm(rel_m - rel0)),
            "tilt_deg_c": float(np.degrees(tilt_c)), "tilt_deg_mjx": float(np.degrees(tilt_m))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="cube,cylinder,sphere,capsule,cylinder_lying")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    args = parser.parse_args()
    for variant in args.variants.split(","):
        for obj in args.objects.split(","):
            print(json.dumps(probe(obj, variant)), flush=True)


if __name__ == "__main__":
    main()
