"""Command lines for train.py and eval.py; the scripts only call these.

Every PPO setting is a flag (`--num_envs 4096`), every task setting a `--task.` flag
(`--task.reward.dist_scale 10`, `--task.object_xy_range 0.1,0.1`), and `--config FILE` reads a JSON
file of the same shape as a run's config.json ({"ppo": {...}, "task": {...}}); flags win over it.
Bad input is one line on stderr and exit code 2, before anything compiles.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from pathlib import Path
from typing import Any, Sequence

from mjx_grasp.config import TaskConfig

#: What each PPO flag means, for --help.
PPO_HELP = {
    "num_timesteps": "total environment steps to train for",
    "num_envs": "parallel environments (thousands on a GPU)",
    "num_eval_envs": "environments per evaluation",
    "num_evals": "evaluations over the run (deterministic episodes; the success curve)",
    "learning_rate": "Adam learning rate",
    "entropy_cost": "entropy bonus weight",
    "discounting": "discount factor gamma",
    "gae_lambda": "GAE lambda",
    "unroll_length": "steps per env per rollout",
    "batch_size": "rollouts per minibatch",
    "num_minibatches": "minibatches per update",
    "num_updates_per_batch": "epochs over each batch",
    "clipping_epsilon": "PPO clip epsilon",
    "reward_scaling": "multiply rewards by this",
    "max_grad_norm": "gradient clipping norm",
    "vf_loss_coefficient": "weight of the value loss",
    "normalize_advantage": "normalise advantages per minibatch",
    "clipping_epsilon_value": "clip the value loss at this epsilon (None: unclipped)",
    "learning_rate_schedule": "none (fixed) or adaptive_kl (learning rate follows desired_kl)",
    "desired_kl": "the KL per minibatch adaptive_kl aims at",
    "learning_rate_min": "adaptive_kl's lowest learning rate",
    "learning_rate_max": "adaptive_kl's highest learning rate",
    "normalize_observations": "running mean/variance observation normalisation",
    "obs_std_floor": "least std of the normalisation (0: Brax's own)",
    "obs_clip": "clip normalised observations to +- this (none: no clip)",
    "policy_hidden_layer_sizes": "policy MLP hidden sizes, e.g. 64,64",
    "value_hidden_layer_sizes": "value MLP hidden sizes, e.g. 128",
    "deterministic_eval": "evaluate deterministically (eval_action_rule), not by sampling",
    "eval_action_rule": "deterministic action: tanh_mean (Brax's) or squashed_mean (the mean of "
                        "the squashed Gaussian); exported with the policy",
    "num_resets_per_eval": "re-draw all start states this often per evaluation interval",
    "seed": "random seed",
    "log_every_steps": "env steps between training-metric logs (0: about 200 per run)",
    "matmul_precision": "jax_default_matmul_precision (highest avoids TF32)",
    "devices": "number of GPUs to use (default: all)",
    "init_policy_std": "with --init-from: start the policy's std at this (default: the file's or checkpoint's)",
    "fresh_value_network": "with --init-from CHECKPOINT: start the value network afresh (a policy file's always is)",
    "init_normaliser_count": "with --init-from: observations its normaliser statistics count as (10**12: fixed; default: a file's 1M, a checkpoint's own)",
    "stagger_episodes": "start each training env's first episode at a random step (envs out of phase)",
    "scripted_start_fraction": "fraction of training envs that start from states along the scripted grasp's path",
    "target_success": "stop once an evaluation reaches this success rate, e.g. 0.95",
    "cpu_replay_episodes": "at the end, export policy.npz and replay it this many episodes in "
                           "CPU MuJoCo (0: off)",
}

class OneLineParser(argparse.ArgumentParser):
    """argparse, but an error is a single line on stderr and exit code 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def fail(prog: str, message: str) -> typing.NoReturn:
    sys.stderr.write(f"{prog}: error: {message}\n")
    sys.exit(2)


def _field_type_name(field: dataclasses.Field) -> str:
    return str(field.type).replace("typing.", "")


def _add_dataclass_flags(parser, cls, prefix: str, help_texts: dict[str, str]):
    for field in dataclasses.fields(cls):
        default = field.default if field.default is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(default) or field.default_factory is not dataclasses.MISSING:
            nested = field.default_factory() if default is None else default
            if dataclasses.is_dataclass(nested):
                _add_dataclass_flags(parser, type(nested), f"{prefix}{field.name}.", {})
                continue
        parser.add_argument(
            f"--{prefix}{field.name}", dest=f"{prefix}{field.name}", default=None, metavar="V",
            help=f"{help_texts.get(field.name, '')} [{_field_type_name(field)}, default {default}]",
        )


def _collect(args: argparse.Namespace, prefix: str) -> dict[str, Any]:
    return {k[len(prefix):]: v for k, v in vars(args).items()
            if k.startswith(prefix) and v is not None}


# ---- train.py --------------------------------------------------------------------------------------

def train_parser() -> argparse.ArgumentParser:
    from mjx_grasp.training import PPOConfig

    parser = OneLineParser(
        prog="train.py",
        description="Train the Panda lift policy with Brax PPO over MJX (GPU if JAX finds one). "
                    "`train.py export RUN_DIR -o policy.npz` writes a run's policy file; "
                    "`train.py imitate -o policy.npz` trains one by imitating a scripted grasp.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--run-dir", default=None,
                        help="output directory (default: runs/<date-time>)")
    parser.add_argument("--resume", metavar="RUN_DIR", default=None,
                        help="continue an interrupted run from its newest checkpoint")
    parser.add_argument("--init-from", metavar="CHECKPOINT", default=None,
                        help="fine-tune: start from a checkpoint's (or a run's newest) params, or "
                             "from a policy file (.npz; its value network starts fresh)")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help='JSON file {"ppo": {...}, "task": {...}}; flags override it')
    parser.add_argument("--preset", default=None, metavar="NAME",
                        help="named settings under the flags and --config (mjx_grasp.presets: "
                             "cpu, gpu, or none; default: gpu on a GPU, cpu otherwise)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    multi = parser.add_argument_group("several hosts (jax.distributed; run one process per host)")
    multi.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                       help="address of process 0; turns on multi-process training")
    multi.add_argument("--num-processes", type=int, default=None, help="processes in all")
    multi.add_argument("--process-id", type=int, default=None, help="this process, 0..N-1")
    ppo = parser.add_argument_group("PPO (Brax)")
    _add_dataclass_flags(ppo, PPOConfig, "", PPO_HELP)
    task = parser.add_argument_group("task (mjx_grasp.default_config fields)")
    _add_dataclass_flags(task, TaskConfig, "task.", {})
    return parser


def _read_config_file(prog: str, path: str) -> tuple[dict, dict]:
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        fail(prog, f"config file not found: {path}")
    except (OSError, ValueError) as err:
        fail(prog, f"config file {path} is not JSON: {err}")
    # A run's own config.json works too: its other keys (start step, versions) are ignored.
    if not isinstance(data, dict) or not ({"ppo", "task", "preset"} & set(data)):
        fail(prog, f"config file {path} must hold an object with 'ppo', 'task' and/or 'preset'")
    return data.get("ppo", {}) or {}, data.get("task", {}) or {}, data.get("preset")


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def train_main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "export":
        return export_main(argv[1:])
    if argv and argv[0] == "imitate":
        return imitate_main(argv[1:])
    parser = train_parser()
    args = parser.parse_args(argv)
    from mjx_grasp import training

    prog = parser.prog
    ppo_over, task_over = _collect(args, ""), _collect(args, "task.")
    for k in list(ppo_over):
        if k.startswith("task.") or k in ("run_dir", "resume", "init_from", "config", "no_progress",
                                          "coordinator", "num_processes", "process_id", "preset"):
            del ppo_over[k]
    if args.coordinator is not None:
        start_distributed(prog, args.coordinator, args.num_processes, args.process_id)
    preset_name = args.preset
    if args.config:
        file_ppo, file_task, file_preset = _read_config_file(prog, args.config)
        ppo_over = {**_flatten(file_ppo), **ppo_over}
        task_over = {**_flatten(file_task), **task_over}
        preset_name = preset_name or file_preset
    if args.resume and args.init_from:
        fail(prog, "--resume and --init-from cannot be combined")
    try:
        if args.resume:
            # Only the step budget may change on resume; the rest is the run's own config.
            if set(ppo_over) - {"num_timesteps"} or task_over:
                fail(prog, "--resume continues a run with its saved config; only "
                           "--num_timesteps may be given")
            run_dir = Path(args.resume)
            config, start, restore = training.prepare_run(
                run_dir, resume=True, num_timesteps=ppo_over.get("num_timesteps"))
        else:
            import jax

            from mjx_grasp.config import default_config

            from mjx_grasp import presets

            preset_name = preset_name or ("cpu" if jax.default_backend() == "cpu" else "gpu")
            chosen = presets.preset(preset_name)
            ppo_over = {**chosen["ppo"], **ppo_over}
            task_over = {**chosen["task"], **task_over}
            base = training.RunConfig(task=default_config(), ppo=training.PPOConfig())
            config = training.run_config_from_overrides(base, ppo_over, task_over)
            run_dir = Path(args.run_dir or _default_run_dir())
            config, start, restore = training.prepare_run(run_dir, config, init_from=args.init_from)
    except (training.ConfigError, ValueError) as err:
        fail(prog, str(err))
    if not args.resume and preset_name != "none":
        print(f"train.py: preset {preset_name!r} for what you did not set (mjx_grasp/presets.py)",
              file=sys.stderr)
    print(f"train.py: run directory {run_dir}", file=sys.stderr)
    stop_on_sigterm(run_dir)
    try:
        result = training.train(run_dir, config if not args.resume else None,
                                resume=bool(args.resume), init_from=args.init_from,
                                show_progress=not args.no_progress,
                                num_timesteps=ppo_over.get("num_timesteps") if args.resume else None)
    except training.ConfigError as err:
        fail(prog, str(err))
    except KeyboardInterrupt:
        print(f"\ntrain.py: interrupted; outputs are in {run_dir}; {resume_hint(run_dir)}",
              file=sys.stderr)
        return 130
    s = result.summary
    line = {k: s[k] for k in ("final_step", "final_success", "wall_s", "compile_s",
                              "train_steps_per_s", "mean_train_steps_per_s")}
    if s.get("best_eval"):
        line["best_step"], line["best_success"] = s["best_eval"]["step"], s["best_eval"]["success"]
    if "cpu_replay" in s:
        line["cpu_replay_success"] = s["cpu_replay"]["success_rate"]
    print(json.dumps(line, default=str))
    return 0


def resume_hint(run_dir) -> str:
    """How to go on from a stopped run: --resume only if it saved a checkpoint."""
    from mjx_grasp import training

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
    signal to the process and then to the process group, so one time limit can arrive as two
    (two times in six here), which ended runs at once, their epoch in flight and summary lost.
    """
    import os
    import signal
    import socket
    import threading
    import time

    from mjx_grasp import training

    reader, writer = socket.socketpair()
    writer.setblocking(False)
    signal.signal(signal.SIGTERM, lambda signum, frame: None)
    signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)

    from tqdm import tqdm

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


def start_distributed(prog: str, coordinator: str, num_processes, process_id) -> None:
    """jax.distributed over the given coordinator; on CPUs the collectives go through gloo."""
    if num_processes is None or process_id is None:
        fail(prog, "--coordinator needs --num-processes and --process-id")
    if num_processes < 1 or not 0 <= process_id < num_processes:
        fail(prog, f"--process-id must be in 0..{num_processes - 1}, got {process_id}")
    import jax

    from mjx_grasp import xla

    if not xla.gpu_likely():
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator, num_processes, process_id)
        from jax.experimental import multihost_utils

        # A first collective while all processes stand at the same point sets up the
        # cross-process context, whose set-up wait is short (30 s with gloo).
        multihost_utils.sync_global_devices("mjx_grasp start")
    except Exception as err:  # connection refused, timeout: one line for the user
        fail(prog, f"jax.distributed could not start at {coordinator}: {str(err).splitlines()[0]}")


def _default_run_dir() -> str:
    import datetime

    return str(Path("runs") / datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))


# ---- train.py export -----------------------------------------------------------------------------

def export_main(argv: Sequence[str]) -> int:
    parser = OneLineParser(prog="train.py export",
                           description="Write a run's (or a checkpoint's) policy as one .npz file.")
    parser.add_argument("run", metavar="RUN_DIR", help="a run directory or a checkpoint folder")
    parser.add_argument("-o", "--output", required=True, help="the .npz file to write")
    parser.add_argument("--best", action="store_true",
                        help="the run's checkpoint whose evaluation had the highest success rate "
                             "(the latest of equals), not its newest")
    args = parser.parse_args(list(argv))
    from mjx_grasp import policy_file, training

    try:
        path = training.export_run(args.run, args.output, best=args.best)
    except (training.ConfigError, policy_file.PolicyFileError, ValueError) as err:
        fail(parser.prog, str(err))
    print(f"wrote {path}")
    return 0


# ---- train.py imitate ----------------------------------------------------------------------------

IMITATION_HELP = {
    "iterations": "DAgger iterations after the first fit to the scripted grasp's episodes",
    "episodes": "episodes rolled out per iteration",
    "expert_noise": "std of the noise on the scripted grasp's arm actions in its noisy episodes",
    "first_fit_steps": "Adam steps of the first fit",
    "fit_steps": "Adam steps of each later fit",
    "first_learning_rate": "learning rate of the first fit",
    "learning_rate": "learning rate of the later fits",
    "minibatch": "samples per Adam step",
    "gripper_weight": "weight of the gripper action in the loss (the arm's: 1)",
    "hidden_layer_sizes": "policy MLP hidden sizes, e.g. 64,64",
    "seed": "random seed (start states, initial weights, minibatches)",
    "workers": "rollout processes",
}


def imitate_main(argv: Sequence[str]) -> int:
    from mjx_grasp import task
    from mjx_grasp.imitation import TRAINING_STARTS, ImitationConfig
    from mjx_grasp.scene import SceneError

    parser = OneLineParser(
        prog="train.py imitate",
        description="Train a policy file by DAgger from the scripted grasp (mjx_grasp.scripted) "
                    "in CPU MuJoCo, on randomised starts (the four Table I objects, object +-3 cm "
                    "in x and +-12 cm in y, joint noise 3%; change them with --task. flags).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("-o", "--output", required=True, help="the .npz policy file to write")
    _add_dataclass_flags(parser.add_argument_group("imitation"), ImitationConfig, "", IMITATION_HELP)
    _add_dataclass_flags(parser.add_argument_group("task (start states)"), TaskConfig, "task.", {})
    args = parser.parse_args(list(argv))
    values = _collect(args, "")
    task_over = {k[len("task."):]: v for k, v in values.items() if k.startswith("task.")}
    imitation_over = {k: v for k, v in values.items() if not k.startswith("task.") and k != "output"}
    if not args.output.endswith(".npz"):
        fail(parser.prog, f"policy file name must end in .npz: {args.output}")
    from mjx_grasp.config import check_ranges, default_config, override

    if ("object" in task_over or "object_xml" in task_over) and "objects" not in task_over:
        task_over["objects"] = ()  # the one object asked for, instead of the default four
    try:
        task_config = override(default_config(), {**TRAINING_STARTS, **task_over})
        check_ranges(task_config)
        config = override(ImitationConfig(), imitation_over)
        task.build(task_config)  # unknown objects, a bad object XML: here, before any work
    except (ValueError, SceneError) as err:
        fail(parser.prog, str(err))
    if config.iterations < 0:
        fail(parser.prog, "--iterations must be >= 0")
    for name in ("episodes", "first_fit_steps", "fit_steps", "minibatch", "workers"):
        if getattr(config, name) <= 0:
            fail(parser.prog, f"--{name} must be > 0")
    if not config.hidden_layer_sizes or min(config.hidden_layer_sizes) <= 0:
        fail(parser.prog, "--hidden_layer_sizes needs positive sizes, e.g. 64,64")
    from mjx_grasp import imitation

    params, record = imitation.dagger(config, task_config)
    path = imitation.export(args.output, params, task_config, record)
    print(f"wrote {path} ({record['samples']} samples, {record['wall_clock_s']} s)")
    return 0


# ---- eval.py -------------------------------------------------------------------------------------

DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "policies" / "panda_lift.npz"


def eval_parser() -> argparse.ArgumentParser:
    from mjx_grasp.policy_file import ACTION_RULES
    from mjx_grasp.scene import OBJECTS

    parser = OneLineParser(
        prog="eval.py",
        description="Replay a policy file in CPU MuJoCo (no GPU, no JAX needed) and report success.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--policy", default=str(DEFAULT_POLICY), help="policy .npz file")
    parser.add_argument("--object", default="cube", choices=OBJECTS, help="Table I object")
    parser.add_argument("--object-xml", default=None, metavar="FILE",
                        help="your own object: an MJCF file with a body that has a free joint")
    parser.add_argument("--trials", type=int, default=10, help="episodes to run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial")
    parser.add_argument("--joint-noise", type=float, default=0.0, metavar="FRACTION",
                        help="start joint noise, up to this fraction of each joint's range")
    parser.add_argument("--object-offset", type=float, nargs=2, default=(0.0, 0.0),
                        metavar=("DX", "DY"), help="shift the object's start, metres")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--video", default=None, metavar="FILE",
                        help="render the first trial offscreen to a .gif or .mp4")
    parser.add_argument("--action-rule", default=None, choices=ACTION_RULES,
                        help="deterministic action: tanh of the Gaussian mean, or the mean of the "
                             "squashed Gaussian (default: the file's own, else tanh_mean)")
    parser.add_argument("--paper", action="store_true",
                        help="run the paper's Tables I and II and print them beside its numbers")
    parser.add_argument("--mjx", action="store_true",
                        help="with --paper: also run every case in batched MJX (needs JAX)")
    return parser


def eval_main(argv: Sequence[str] | None = None) -> int:
    parser = eval_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.trials <= 0:
        fail(prog, f"--trials must be positive, got {args.trials}")
    if not 0.0 <= args.joint_noise <= 1.0:
        fail(prog, f"--joint-noise must be a fraction in [0, 1], got {args.joint_noise}")
    if args.video and Path(args.video).suffix.lower() not in (".gif", ".mp4"):
        fail(prog, f"--video must name a .gif or .mp4 file, got {args.video}")
    from mjx_grasp import evaluation, policy_file, scene, task

    if Path(args.policy) == DEFAULT_POLICY and not DEFAULT_POLICY.is_file():
        fail(prog, f"no policy ships at {DEFAULT_POLICY} yet: pass --policy FILE "
                   "(train.py export RUN_DIR -o FILE writes one)")
    try:
        policy = policy_file.NumpyPolicy.load(args.policy)
        policy.check_task(task.OBSERVATION_SIZE, task.ACTION_SIZE)
        if args.action_rule:
            policy = policy.with_action_rule(args.action_rule)
        if args.object_xml:
            scene.load_model(object_xml=args.object_xml)  # checks the file before any trial
    except (policy_file.PolicyFileError, scene.SceneError) as err:
        fail(prog, str(err))

    if args.paper:
        tables = evaluation.paper_protocol(
            policy, args.seed, with_mjx=args.mjx,
            progress=None if args.json else (lambda s: print(f"  running {s}", file=sys.stderr)))
        if args.json:
            print(json.dumps({"policy": args.policy, "action_rule": policy.action_rule, "tables": tables}))
        else:
            print(evaluation.format_tables(tables))
        return 0

    case = evaluation.Case("custom", args.object, args.joint_noise, tuple(args.object_offset),
                           args.trials, object_xml=args.object_xml)
    frames = []
    on_step = None
    renderer = None
    if args.video:
        from mjx_grasp import video

        try:
            renderer = video.FrameRecorder(evaluation.case_config(policy, case))
        except video.VideoError as err:
            fail(prog, str(err))
        on_step = renderer.capture
    trials = evaluation.run_case(policy, case, args.seed, on_step)
    summary = evaluation.summarize(trials)
    if renderer is not None:
        frames = renderer.save(args.video)
    if args.json:
        print(json.dumps({"policy": args.policy, "action_rule": policy.action_rule,
                          "object": args.object_xml or args.object,
                          "joint_noise": args.joint_noise, "object_offset": list(args.object_offset),
                          "seed": args.seed, **summary, "video": args.video}))
    else:
        for t in trials:
            status = "success" if t.success else "failure"
            first = "" if t.first_success_step is None else f", held from step {t.first_success_step}"
            print(f"trial {t.seed}: {status} (lifted {t.max_lift * 100:.1f} cm{first})")
        print(f"{summary['successes']}/{summary['trials']} successful "
              f"({summary['success_rate']:.0%}) with {args.object_xml or args.object}")
        if args.video:
            print(f"video of trial {args.seed}: {args.video} ({frames} frames)")
    return 0
