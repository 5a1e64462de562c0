"""train.py: train (or resume, or fine-tune), `train.py export`, `train.py imitate`."""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Sequence

import jax

from mjx_grasp import imitation, policy_file, presets, task, training
from mjx_grasp.cli import (
    OneLineParser, add_dataclass_flags, collect, fail, flatten, read_config_file)
from mjx_grasp.config import TaskConfig, check_ranges, default_config, override
from mjx_grasp.scene import SceneError

#: train.py's own flags, not PPOConfig fields.
RUN_FLAGS = ("run_dir", "resume", "init_from", "config", "preset", "no_progress", "coordinator",
             "num_processes", "process_id")
#: What the CPU preset gets to, said at launch (docs/experiments.md has the runs).
CPU_NOTE = ("train.py: on a CPU the 'cpu' preset shows PPO learning but, from scratch, rarely a "
            "success within its 2M steps (the paper's reward first succeeded at 3.84M steps in one "
            "seed of five); `python train.py imitate -o policy.npz` gives a policy that lifts the "
            "cube in about 3 minutes")


def train_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="train.py",
        description="Train the Panda lift policy with Brax PPO over MJX (GPU if JAX finds one). "
                    "`train.py export RUN_DIR -o policy.npz` writes a run's policy file; "
                    "`train.py imitate -o policy.npz` trains one by imitating a scripted grasp.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--run-dir", default=None,
                        help="output directory (default: runs/<date-time>)")
    parser.add_argument("--resume", metavar="RUN_DIR", default=None,
                        help="continue an interrupted run from its newest checkpoint")
    parser.add_argument("--init-from", metavar="CHECKPOINT", default=None,
                        help="fine-tune: start from a checkpoint's (or a run's newest) params, or "
                             "from a policy file (.npz; its value network starts fresh)")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help='JSON file {"preset": NAME, "ppo": {...}, "task": {...}}; flags '
                             "override it")
    parser.add_argument("--preset", default=None, metavar="NAME",
                        help="named settings under the flags and --config (mjx_grasp/presets.py: "
                             "cpu, gpu, or none; default: gpu on a GPU, cpu otherwise)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    multi = parser.add_argument_group("several hosts (jax.distributed; run one process per host)")
    multi.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                       help="address of process 0, or 'auto' (from Slurm, Open MPI or "
                            "Kubernetes); turns on multi-process training")
    multi.add_argument("--num-processes", type=int, default=None, help="processes in all")
    multi.add_argument("--process-id", type=int, default=None, help="this process, 0..N-1")
    add_dataclass_flags(parser.add_argument_group("PPO (Brax)"), training.PPOConfig)
    add_dataclass_flags(parser.add_argument_group("task (mjx_grasp.default_config fields)"),
                        TaskConfig, "task.")
    return parser


def requested_changes(prog: str, args: argparse.Namespace) -> tuple[dict, dict, str | None]:
    """(PPO changes, task changes, preset name) from --config and the flags (flags win)."""
    ppo_over = {k: v for k, v in collect(args, "").items()
                if not k.startswith("task.") and k not in RUN_FLAGS}
    task_over, preset_name = collect(args, "task."), args.preset
    if args.config:
        file_ppo, file_task, file_preset = read_config_file(prog, args.config)
        ppo_over = {**flatten(file_ppo), **ppo_over}
        task_over = {**flatten(file_task), **task_over}
        preset_name = preset_name or file_preset
    return ppo_over, task_over, preset_name


def planned_run(prog: str, args: argparse.Namespace):
    """(run directory, config, new step budget, preset name) of the run asked for, checked
    before anything is written (ConfigError). A resume has no config (its own is read) and no
    preset; a new run no new budget."""
    ppo_over, task_over, preset_name = requested_changes(prog, args)
    if args.resume:
        # Only the step budget may change on resume; the rest is the run's own config.
        if set(ppo_over) - {"num_timesteps"} or task_over:
            fail(prog, "--resume continues a run with its saved config; only --num_timesteps "
                       "may be given")
        run_dir = Path(args.resume)
        training.prepare_run(run_dir, resume=True, num_timesteps=ppo_over.get("num_timesteps"))
        return run_dir, None, ppo_over.get("num_timesteps"), None
    preset_name = preset_name or ("cpu" if jax.default_backend() == "cpu" else "gpu")
    chosen = presets.preset(preset_name)
    base = training.RunConfig(task=default_config(), ppo=training.PPOConfig())
    config = training.run_config_from_overrides(base, {**chosen["ppo"], **ppo_over},
                                                {**chosen["task"], **task_over})
    run_dir = Path(args.run_dir or Path("runs") / datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))
    config, _, _ = training.prepare_run(run_dir, config, init_from=args.init_from)
    return run_dir, config, None, preset_name


def final_line(summary: dict[str, Any]) -> str:
    """The one JSON line a finished run prints."""
    line = {k: summary[k] for k in ("final_step", "final_success", "wall_s", "compile_s",
                                    "train_steps_per_s", "mean_train_steps_per_s")}
    best = summary.get("best_eval")
    if best and best["success"] > 0:
        line["best_step"], line["best_success"] = best["step"], best["success"]
    elif best:
        line["best_eval"] = "no evaluation succeeded"
    if "cpu_replay" in summary:
        line["cpu_replay_success"] = summary["cpu_replay"]["success_rate"]
    return json.dumps(line, default=str)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "export":
        return export_main(argv[1:])
    if argv and argv[0] == "imitate":
        return imitate_main(argv[1:])
    parser = train_parser()
    args = parser.parse_args(argv)
    prog = parser.prog  # (--coordinator has started jax.distributed already: train.py)
    if args.resume and args.init_from:
        fail(prog, "--resume and --init-from cannot be combined")
    try:
        run_dir, config, new_budget, preset_name = planned_run(prog, args)
    except (training.ConfigError, ValueError) as err:
        fail(prog, str(err))
    if preset_name not in (None, "none"):
        print(f"train.py: preset {preset_name!r} for what you did not set (mjx_grasp/presets.py)",
              file=sys.stderr)
    if preset_name == "cpu":
        print(CPU_NOTE, file=sys.stderr)
    print(f"train.py: run directory {run_dir}", file=sys.stderr)
    stop_on_sigterm(run_dir)
    try:
        result = training.train(run_dir, config, resume=bool(args.resume),
                                init_from=args.init_from, show_progress=not args.no_progress,
                                num_timesteps=new_budget)
    except training.ConfigError as err:
        fail(prog, str(err))
    except (training.Diverged, training.RunStopped) as err:
        print(f"train.py: stopped: {err}; {resume_hint(run_dir)}", file=sys.stderr)
        if jax.process_count() > 1:
            # jax.distributed's shutdown at exit waits for every process, a lost one for its
            # heartbeat timeout, and then aborts with a page of C++ log: leave without it.
            sys.stderr.flush()
            sys.stdout.flush()
            os._exit(1)
        return 1
    except KeyboardInterrupt:
        print(f"\ntrain.py: interrupted; outputs are in {run_dir}; {resume_hint(run_dir)}",
              file=sys.stderr)
        return 130
    print(final_line(result.summary))
    return 0


def resume_hint(run_dir) -> str:
    """How to go on from a stopped run: --resume only if it saved a checkpoint."""
    if training.latest_checkpoint(run_dir) is None:
        return "no checkpoint was saved yet"
    return f"continue with: python train.py --resume {run_dir}"


SAME_SIGTERM_S = 1.0  # seconds within which a repeated SIGTERM is the first one again (below)


def stop_on_sigterm(run_dir) -> None:
    """A time limit or a cluster stop: the first SIGTERM ends the run after the epoch in flight (its
    checkpoint and summary written), a second one at once (the epoch in flight is lost, the
    checkpoints before it are kept).

    A Python signal handler runs only when the main thread is back in the interpreter, and a jitted
    epoch keeps it in XLA for minutes. So the handler does nothing itself: the C-level handler
    writes the signal's number to a wakeup socket, and a thread reading it acts at once.

    A SIGTERM within SAME_SIGTERM_S of the first counts as the same one: GNU timeout sends its
    signal to the process and then to the process group, so one time limit can arrive as two.
    """
    from tqdm import tqdm

    reader, writer = socket.socketpair()
    writer.setblocking(False)
    signal.signal(signal.SIGTERM, lambda signum, frame: None)
    signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)

    def say(line):  # above a live progress bar, not onto its line
        tqdm.write(line, file=sys.stderr)
        sys.stderr.flush()

    def watch(reader, writer):  # holds both: the wakeup fd is only the writer's number
        first = None
        while True:
            for signum in reader.recv(64):
                if signum != signal.SIGTERM:
                    continue
                if first is None:
                    first = time.monotonic()
                    training.request_stop()
                    say("train.py: stop requested (SIGTERM); ending after the epoch in flight "
                        "(a second SIGTERM ends it now)")
                elif time.monotonic() - first >= SAME_SIGTERM_S:
                    say(f"train.py: stopped (second SIGTERM); outputs are in {run_dir}; "
                        f"{resume_hint(run_dir)}")
                    sys.stdout.flush()
                    os._exit(143)

    threading.Thread(target=watch, args=(reader, writer), name="sigterm-watch", daemon=True).start()


def export_main(argv: Sequence[str]) -> int:
    parser = OneLineParser(prog="train.py export",
                           description="Write a run's (or a checkpoint's) policy as one .npz file.")
    parser.add_argument("run", metavar="RUN_DIR", help="a run directory or a checkpoint folder")
    parser.add_argument("-o", "--output", required=True, help="the .npz file to write")
    parser.add_argument("--best", action="store_true",
                        help="the run's checkpoint whose evaluation had the highest success rate "
                             "(the latest of equals), not its newest")
    args = parser.parse_args(list(argv))
    try:
        path = training.export_run(args.run, args.output, best=args.best)
    except (training.ConfigError, policy_file.PolicyFileError, ValueError) as err:
        fail(parser.prog, str(err))
    print(f"wrote {path}")
    return 0


def imitate_main(argv: Sequence[str]) -> int:
    parser = OneLineParser(
        prog="train.py imitate",
        description="Train a policy file by DAgger from the scripted grasp (mjx_grasp.scripted) "
                    "in CPU MuJoCo, on randomised starts (the four Table I objects, object +-3 cm "
                    "in x and +-12 cm in y, joint noise 3%; change them with --task. flags).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("-o", "--output", required=True, help="the .npz policy file to write")
    add_dataclass_flags(parser.add_argument_group("imitation"), imitation.ImitationConfig)
    add_dataclass_flags(parser.add_argument_group("task (start states)"), TaskConfig, "task.")
    args = parser.parse_args(list(argv))
    values = collect(args, "")
    task_over = {k[len("task."):]: v for k, v in values.items() if k.startswith("task.")}
    imitation_over = {k: v for k, v in values.items() if not k.startswith("task.") and k != "output"}
    if not args.output.endswith(".npz"):
        fail(parser.prog, f"policy file name must end in .npz: {args.output}")
    if ("object" in task_over or "object_xml" in task_over) and "objects" not in task_over:
        task_over["objects"] = ()  # the one object asked for, instead of the default four
    try:
        task_config = override(default_config(), {**imitation.TRAINING_STARTS, **task_over})
        check_ranges(task_config)
        config = override(imitation.ImitationConfig(), imitation_over)
        imitation.check(config)
        task.build(task_config)  # unknown objects, a bad object XML: here, before any work
    except (ValueError, SceneError) as err:
        fail(parser.prog, str(err))
    params, record = imitation.dagger(config, task_config)
    path = imitation.export(args.output, params, task_config, record)
    print(f"wrote {path} ({record['samples']} samples, {record['wall_clock_s']} s)")
    return 0
