"""Checks beyond the paper's protocol that the policy cards cite, in CPU MuJoCo: one JSON line a file.

  PYTHONPATH=. python benchmarks/cpu_checks.py policies/panda_lift.npz policies/panda_lift_gpu.npz

Each count is successful episodes (deterministic policy, seeds as named):
  noise2_cube_s100_139           the cube, joint noise 2%, seeds 100-139 (of 40)
  cube_y{+0.08,-0.08,+0.10}_noise1_s200_219
                                 the cube moved 8 cm either way or 10 cm in y, joint noise 1%,
                                 seeds 200-219 (of 20 each)
  OBJECT_noise2_s300_319         the smaller cube, screwdriver, cylinder, joint noise 2%,
                                 seeds 300-319 (of 20 each)
  OBJECT_grid15                  the cube, screwdriver, cylinder at x -3, 0, +3 cm by
                                 y -12, -6, 0, +6, +12 cm, no noise (of 15 each)
  cube_y+-14_+16                 the cube at y +14, -14, +16 cm, beyond the training range (of 3)
"""

from mjx_grasp import runtime

runtime.configure()

import argparse
import json

from mjx_grasp import NumpyPolicy
from mjx_grasp.evaluation import Case, run_case

GRID_X = (-0.03, 0.0, 0.03)
GRID_Y = (-0.12, -0.06, 0.0, 0.06, 0.12)


def checks(policy: NumpyPolicy) -> dict[str, int]:
    def successes(case: Case, seed: int) -> int:
        return sum(trial.success for trial in run_case(policy, case, seed=seed))

    out = {"noise2_cube_s100_139": successes(Case("noise", "cube", joint_noise=0.02, trials=40), 100)}
    for dy in (0.08, -0.08, 0.10):
        case = Case("offset", "cube", joint_noise=0.01, object_offset=(0.0, dy), trials=20)
        out[f"cube_y{dy:+.2f}_noise1_s200_219"] = successes(case, 200)
    for obj in ("small_cube", "screwdriver", "cylinder"):
        out[f"{obj}_noise2_s300_319"] = successes(Case("noise", obj, joint_noise=0.02, trials=20), 300)
    for obj in ("cube", "screwdriver", "cylinder"):
        out[f"{obj}_grid15"] = sum(successes(Case("grid", obj, object_offset=(dx, dy), trials=1), 0)
                                   for dx in GRID_X for dy in GRID_Y)
    out["cube_y+-14_+16"] = sum(successes(Case("far", "cube", object_offset=(0.0, dy), trials=1), 0)
                                for dy in (0.14, -0.14, 0.16))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="policy .npz files")
    for path in parser.parse_args().policies:
        print(json.dumps({"policy": path, **checks(NumpyPolicy.load(path))}), flush=True)


if __name__ == "__main__":
    main()
