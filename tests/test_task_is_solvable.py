"""The scripted grasp (`mjx_grasp.scripted`: resolved-rate control on the grip site's Jacobian,
phases read from the state) lifts the cube in the CPU twin through the task's own actions and
control law: the task can be done, and the success flag fires when it is."""

import numpy as np
import pytest

from mjx_grasp.replay import CpuTwin
from mjx_grasp.scripted import ScriptedGrasp


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.0, 0.10)])
def test_scripted_grasp_lifts_the_cube_and_success_fires(offset):
    twin = CpuTwin(overrides={"object_offset": offset})
    twin.reset()
    expert, ids, succeeded_at = ScriptedGrasp(), twin.ids, None
    for t in range(twin.config.episode_length):
        result = twin.step(expert(twin))
        assert not result.done
        if result.success and succeeded_at is None:
            succeeded_at = t
            assert result.terms["grasp"] == 0.5 and result.terms["success"] == 2.0
    assert succeeded_at is not None
    assert result.success  # still held at the episode's end, where trials are counted
    assert twin.data.xpos[ids.object_body][2] > 0.13


def test_scripted_grasp_closes_only_at_the_object_and_lifts_only_when_held():
    """Its phases: open while away from the object, closing once at it, lifting once held."""
    twin = CpuTwin()
    twin.reset()
    expert = ScriptedGrasp()
    target, gripper, lifting = expert.phase_target(twin)
    assert gripper == -1.0 and not lifting
    obj = twin.rules.object_pos(twin.data, np)
    np.testing.assert_allclose(target, obj + [0, 0, expert.config.hover], atol=1e-6)  # above it first
    phases = []
    for _ in range(twin.config.episode_length):
        phases.append(expert.phase_target(twin)[1:])
        twin.step(expert(twin))
    first_close = next(i for i, (g, _) in enumerate(phases) if g > 0)
    first_lift = next(i for i, (_, lift) in enumerate(phases) if lift)
    assert 0 < first_close < first_lift
    assert all(g > 0 for g, _ in phases[first_close:])  # it does not let go once it has closed
