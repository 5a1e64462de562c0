"""Success of policy files over one fixed grid of randomised starts, in CPU MuJoCo.

  PYTHONPATH=. python benchmarks/start_grid.py policies/panda_lift_imitation.npz other.npz

The grid: the four Table I objects x 7 object offsets (the nominal place, (+-6, +-6) cm, and
(0, +-10) cm) x 2 seeds of joint noise 2% (seeds 500, 501): 56 episodes a file, the same for every
file, so that files compare start for start. Prints one JSON line per file.
"""

from mjx_grasp import runtime

runtime.configure()

import argparse
import json

from mjx_grasp import NumpyPolicy
from mjx_grasp.evaluation import Case, run_case

OBJECTS = ("cube", "small_cube", "cylinder", "screwdriver")
OFFSETS = ((0.0, 0.0), (0.06, 0.06), (-0.06, 0.06), (0.06, -0.06), (-0.06, -0.06),
           (0.0, 0.1), (0.0, -0.1))
SEEDS = 2  # noise seeds per object and offset


def grid_successes(policy: NumpyPolicy, seeds: int = SEEDS, first_seed: int = 500) -> dict[str, int]:
    """Successful episodes per object (of len(OFFSETS) * seeds)."""
    return {obj: sum(trial.success
                     for offset in OFFSETS
                     for trial in run_case(policy, Case(obj, obj, joint_noise=0.02,
                                                        object_offset=offset, trials=seeds),
                                           seed=first_seed))
            for obj in OBJECTS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="policy .npz files")
    for path in parser.parse_args().policies:
        per_object = grid_successes(NumpyPolicy.load(path))
        print(json.dumps({"policy": path, "successes": per_object,
                          "total": sum(per_object.values()),
                          "episodes": len(OBJECTS) * len(OFFSETS) * SEEDS}))


if __name__ == "__main__":
    main()
