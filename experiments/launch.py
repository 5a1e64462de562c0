"""Run named experiments (experiments/NAME.json, train.py --config files) side by side.

  python experiments/launch.py gpu gpu_paper_reward --seeds 0 1 --seconds 540 --pack DIR

Each experiment and seed is one `train.py` process writing runs/experiments/NAME-sN; on a GPU
they share the card (each takes an equal part of its memory). A run ends at its own target or
budget, or after --seconds (SIGTERM: it finishes the epoch in flight, its checkpoint and
summary written; it is killed --grace seconds later, 120 by default: an epoch of the object family
with its evaluation took over 60 s on an H100). With --pack DIR, each run's small files
(config, summaries, metrics, plots, policy file, log; no checkpoints) go to DIR/NAME-sN.tgz.
A run directory that already holds a run is resumed with its own config and seed (flags after
-- must then be ones a resume takes, such as --num_timesteps); --runs-dir starts afresh elsewhere.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tarfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
SMALL = ("config.json", "resume-*.json", "summary*.json", "metrics.jsonl", "*.png", "policy.npz",
         "train.log")


def pack(run_dir: Path, archive: Path) -> None:
    with tarfile.open(archive, "w:gz") as tar:
        for pattern in SMALL:
            for path in sorted(run_dir.glob(pattern)):
                tar.add(path, arcname=f"{run_dir.name}/{path.name}")


def train_command(name: str, seed: int, run_dir: Path, extra: list[str]) -> list[str]:
    """train.py's command line for one run: a new run from the named config and seed, or, where
    run_dir already holds a run, its resume (which takes the run's own config and seed)."""
    cmd = [sys.executable, str(ROOT / "train.py"), "--no-progress", *extra]
    if (run_dir / "config.json").exists():
        return cmd + ["--resume", str(run_dir)]
    return cmd + ["--config", str(HERE / f"{name}.json"), "--seed", str(seed),
                  "--run-dir", str(run_dir)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="+", help="experiment names (files in experiments/)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--seconds", type=float, default=None, help="stop every run after this")
    parser.add_argument("--grace", type=float, default=120,
                        help="seconds between the SIGTERM at --seconds and a SIGKILL")
    parser.add_argument("--runs-dir", default=str(ROOT / "runs" / "experiments"))
    parser.add_argument("--pack", default=None, metavar="DIR", help="archive each run's small files here")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    parser.epilog = "Flags after -- go to every run's train.py."
    args, extra = parser.parse_args(argv[:cut]), argv[cut + 1:]
    missing = [n for n in args.names if not (HERE / f"{n}.json").is_file()]
    if missing:
        known = sorted(p.stem for p in HERE.glob("*.json"))
        print(f"launch.py: error: no experiment {', '.join(missing)} (known: {', '.join(known)})",
              file=sys.stderr)
        return 2
    runs = [(name, seed) for name in args.names for seed in args.seeds]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{min(0.75, 0.9 / len(runs)):.2f}")
    procs = []
    for name, seed in runs:
        run_dir = Path(args.runs_dir) / f"{name}-s{seed}"
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        log = open(f"{run_dir}.log", "a")
        cmd = train_command(name, seed, run_dir, extra)
        procs.append((run_dir, log, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log,
                                                     stderr=subprocess.STDOUT)))
        print(f"launch.py: {' '.join(cmd[1:])}", flush=True)
    stop_at = float("inf") if args.seconds is None else time.time() + args.seconds
    # SIGTERM at the deadline (each run ends after its epoch in flight), SIGKILL --grace s later
    signals = [(stop_at, signal.SIGTERM), (stop_at + args.grace, signal.SIGKILL)]
    while any(p.poll() is None for *_, p in procs):
        if signals and time.time() > signals[0][0]:
            for *_, p in procs:
                if p.poll() is None:
                    p.send_signal(signals[0][1])
            signals.pop(0)
        time.sleep(1)
    for run_dir, log, p in procs:
        log.close()
        tail = Path(f"{run_dir}.log").read_text().strip().splitlines()[-1:]
        print(f"{run_dir.name}: exit {p.returncode}: {tail[0] if tail else ''}", flush=True)
        if args.pack and run_dir.is_dir():
            (run_dir / "train.log").write_text(Path(f"{run_dir}.log").read_text())
            Path(args.pack).mkdir(parents=True, exist_ok=True)
            pack(run_dir, Path(args.pack) / f"{run_dir.name}.tgz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
