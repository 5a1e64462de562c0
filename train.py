#!/usr/bin/env python3
"""Train the Panda lift policy: `python train.py --help`. The logic is in mjx_grasp.cli/training."""

import sys

from mjx_grasp.cli import train_main

if __name__ == "__main__":
    sys.exit(train_main())
