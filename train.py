#!/usr/bin/env python3
"""Train the Panda lift policy: `python train.py --help`. The logic is in mjx_grasp.cli.train."""

import sys

from mjx_grasp import runtime

runtime.configure(mjx=False)
runtime.start_distributed(sys.argv[1:])  # before anything (mujoco.mjx's import) makes JAX arrays
runtime.import_mjx_quietly()

from mjx_grasp.cli.train import main  # noqa: E402  (after the set-up above)

if __name__ == "__main__":
    sys.exit(main())
