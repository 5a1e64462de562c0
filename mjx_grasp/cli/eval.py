"""eval.py: replay a policy file in CPU MuJoCo (no JAX unless --mjx), one case or the paper's
Tables I and II."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

from mjx_grasp import evaluation, policy_file, runtime, scene, suite, task
from mjx_grasp.cli import OneLineParser, fail
from mjx_grasp.config import FRICTION_CONES, check_ranges, default_config, override

DEFAULT_POLICY = Path(__file__).resolve().parents[2] / "policies" / "panda_lift.npz"


def eval_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="eval.py",
        description="Replay a policy file in CPU MuJoCo (no GPU, no JAX needed) and report success.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--policy", default=str(DEFAULT_POLICY), help="policy .npz file")
    parser.add_argument("--object", default="cube", choices=scene.OBJECTS, help="object: a Table I one or one of the family")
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
    parser.add_argument("--action-rule", default=None, choices=policy_file.ACTION_RULES,
                        help="deterministic action: tanh of the Gaussian mean, or the mean of the "
                             "squashed Gaussian (default: the file's own, else tanh_mean)")
    parser.add_argument("--friction-cone", default=None, choices=FRICTION_CONES,
                        help="replay with this friction cone (task.friction_cone; default: the "
                             "file's own)")
    parser.add_argument("--paper", action="store_true",
                        help="run the paper's Tables I and II and print them beside its numbers")
    parser.add_argument("--suite", default=None, choices=("objects",),
                        help="objects: the held-out objects (mjx_grasp/suite.py), a table per "
                             "object family")
    parser.add_argument("--mjx", action="store_true",
                        help="with --paper or --suite: also run every case in batched MJX "
                             "(needs JAX)")
    return parser


def checked_policy(prog: str, args: argparse.Namespace) -> policy_file.NumpyPolicy:
    """The policy file and the case's settings, checked before any trial (one line, exit 2)."""
    if args.trials <= 0:
        fail(prog, f"--trials must be positive, got {args.trials}")
    if args.video and Path(args.video).suffix.lower() not in (".gif", ".mp4"):
        fail(prog, f"--video must name a .gif or .mp4 file, got {args.video}")
    if Path(args.policy) == DEFAULT_POLICY and not DEFAULT_POLICY.is_file():
        fail(prog, f"no policy ships at {DEFAULT_POLICY} yet: pass --policy FILE "
                   "(train.py export RUN_DIR -o FILE writes one)")
    try:
        check_ranges(override(default_config(), {"joint_noise": args.joint_noise}))
        policy = policy_file.NumpyPolicy.load(args.policy)
        policy.check_task(task.OBSERVATION_SIZE, task.ACTION_SIZE)
        if args.action_rule:
            policy = policy.with_action_rule(args.action_rule)
        if args.friction_cone:
            policy = policy.with_task_changes({"friction_cone": args.friction_cone})
        if args.object_xml:
            scene.load_model(object_xml=args.object_xml)  # checks the file before any trial
    except (ValueError, policy_file.PolicyFileError, scene.SceneError) as err:
        fail(prog, str(err).replace("task.joint_noise", "--joint-noise"))
    return policy


def print_trials(args, case: evaluation.Case, trials, summary, frames: int) -> None:
    """The human-readable report: the file, each trial (once, for a deterministic case), the
    count."""
    print(f"policy {args.policy} ({case_name(args)})")
    deterministic = case.joint_noise == 0
    if deterministic:
        print(f"no start noise: policy and simulator are deterministic, so the {len(trials)} "
              f"trials repeat one run")
    for t in trials[:1] if deterministic else trials:
        status = "success" if t.success else "failure"
        first = "" if t.first_success_step is None else f", held from step {t.first_success_step}"
        print(f"trial {t.seed}: {status} (lifted {t.max_lift * 100:.1f} cm{first})")
    print(f"{summary['successes']}/{summary['trials']} successful ({summary['success_rate']:.0%}) "
          f"with {case_name(args)}")
    if args.video:
        print(f"video of trial {args.seed}: {args.video} ({frames} frames)")


def case_name(args) -> str:
    return args.object_xml or args.object


def run_case(prog: str, args, policy) -> int:
    case = evaluation.Case("custom", args.object, args.joint_noise, tuple(args.object_offset),
                           args.trials, object_xml=args.object_xml)
    renderer = None
    if args.video:
        from mjx_grasp import video  # only here: it needs an OpenGL context

        try:
            renderer = video.FrameRecorder(evaluation.case_config(policy, case))
        except video.VideoError as err:
            fail(prog, str(err))
    trials = evaluation.run_case(policy, case, args.seed, renderer.capture if renderer else None)
    summary = evaluation.summarize(trials)
    frames = renderer.save(args.video) if renderer else 0
    if args.json:
        print(json.dumps({"policy": args.policy, "action_rule": policy.action_rule,
                          "object": case_name(args), "joint_noise": args.joint_noise,
                          "object_offset": list(args.object_offset), "seed": args.seed, **summary,
                          "video": args.video}))
    else:
        print_trials(args, case, trials, summary, frames)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = eval_parser()
    args = parser.parse_args(argv)
    policy = checked_policy(parser.prog, args)
    if args.paper and args.suite:
        fail(parser.prog, "--paper and --suite are two protocols: give one of them")
    if args.mjx and not (args.paper or args.suite):
        fail(parser.prog, "--mjx goes with --paper or --suite")
    if not (args.paper or args.suite):
        return run_case(parser.prog, args, policy)
    if args.mjx:
        runtime.import_mjx_quietly()
    say = None if args.json else (lambda s: print(f"  running {s}", file=sys.stderr))
    if say:
        say(f"policy {args.policy}")
    if args.suite:
        result = suite.run(policy, with_mjx=args.mjx, progress=say)
        print(json.dumps({"policy": args.policy, "action_rule": policy.action_rule, **result})
              if args.json else suite.format_table(result))
        return 0
    tables = evaluation.paper_protocol(policy, args.seed, with_mjx=args.mjx, progress=say)
    if args.json:
        print(json.dumps({"policy": args.policy, "action_rule": policy.action_rule,
                          "tables": tables}))
    else:
        print(evaluation.format_tables(tables))
    return 0
