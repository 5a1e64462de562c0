"""A scripted grasp (resolved-rate control on the grip site Jacobian) lifts the cube in the CPU twin:
the task can be done under this control law, and the success flag fires when it is."""

import mujoco
import numpy as np

from mjx_grasp.replay import CpuTwin


def _toward(twin, target, grip, gain=4.0):
    m, d, ids = twin.model, twin.data, twin.ids
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, ids.grip_site)
    jac = np.vstack([jacp, jacr])[:, ids.arm_dof_adr]
    z_axis = d.site_xmat[ids.grip_site].reshape(3, 3)[:, 2]
    twist = np.concatenate([gain * (target - d.site_xpos[ids.grip_site]),
                            2.0 * np.cross(z_axis, [0, 0, -1.0])])  # keep pointing down
    qd = np.linalg.lstsq(jac, twist, rcond=None)[0]
    return np.concatenate([np.clip(qd / twin.rules.velocity_scale, -1, 1), [grip]])


def test_scripted_grasp_lifts_the_cube_and_success_fires():
    twin = CpuTwin()
    twin.reset()
    ids, succeeded_at = twin.ids, None
    for t in range(600):
        obj = twin.data.xpos[ids.object_body].copy()
        if t < 200:
            target, grip = obj + [0, 0, 0.1], -1.0  # above the cube, open
        elif t < 360:
            target, grip = obj, -1.0  # down around it
        elif t < 420:
            target, grip = obj, 1.0  # close
        else:
            target, grip = np.array([0.5, 0.0, 0.25]), 1.0  # lift
        result = twin.step(_toward(twin, target, grip))
        assert not result.done
        if result.success and succeeded_at is None:
            succeeded_at = t
            assert result.terms["grasp"] == 0.5 and result.terms["success"] == 2.0
    assert succeeded_at is not None
    assert twin.data.xpos[ids.object_body][2] > 0.13
