"""Training with Brax PPO on the installed jax: a tiny CPU run, resume, fine-tune, bad arguments."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from mjx_grasp import compat, training
from mjx_grasp.config import default_config, override

ROOT = Path(__file__).resolve().parent.parent
TINY_PPO = dict(num_envs=4, batch_size=4, num_minibatches=2, unroll_length=5, num_timesteps=120,
                num_evals=2, num_eval_envs=2)


def tiny_config(**task_changes):
    task = override(default_config(), {"episode_length": 20, **task_changes})
    return training.RunConfig(task=task, ppo=override(training.PPOConfig(), TINY_PPO))


def _observations_counted(normaliser) -> int:
    """Brax's running-statistics count: an integer, or a UInt64 of two 32-bit halves."""
    count = normaliser.count
    return int(count.hi) * 2**32 + int(count.lo) if hasattr(count, "hi") else int(count)


def _records(run_dir):
    return [json.loads(l) for l in (run_dir / "metrics.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs") / "tiny"
    result = training.train(run_dir, tiny_config(), show_progress=False)
    return run_dir, result


def test_training_runs_and_writes_its_outputs(tiny_run):
    run_dir, result = tiny_run
    assert result.final_step >= 120
    records = _records(run_dir)
    evals = [r for r in records if r["kind"] == "eval"]
    assert len(evals) == 3 and evals[0]["step"] == 0  # before training, then 2 evaluations
    # training episodes are logged only when asked (log_training_episodes: a host callback,
    # which keeps the epoch out of JAX's persistent cache)
    assert not [r for r in records if r["kind"] == "train"]
    for r in evals[1:]:
        for loss in ("training/total_loss", "training/policy_loss", "training/v_loss"):
            assert math.isfinite(r[loss])
        assert 0.0 <= r["eval/episode_success_delta"] <= 1.0
    for png in ("reward.png", "success.png"):
        assert (run_dir / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if sys.platform == "linux":  # every record says how much host memory the run held
        assert all(r["host/memory_mb"] > 100 for r in records)
    assert list((run_dir / "tensorboard").glob("events.out.tfevents.*"))
    saved = json.loads((run_dir / "config.json").read_text())
    assert saved["ppo"]["num_envs"] == 4 and saved["task"]["episode_length"] == 20
    assert saved["ppo"]["policy_hidden_layer_sizes"] == [64, 64]
    assert "--xla_cpu_use_fusion_emitters=false" in saved["xla_flags"]  # what XLA compiled with
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["compile_s"] > 0 and summary["train_steps_per_s"] > 0
    if sys.platform == "linux":
        assert summary["legs"][-1]["host_memory_mb"]["last_eval"] == evals[-1]["host/memory_mb"]
    # the run's mean speed: its steps to the last evaluation over Brax's training time there
    assert summary["mean_train_steps_per_s"] == pytest.approx(
        evals[-1]["step"] / evals[-1]["training/walltime"])
    # The evaluation (an episode's scan) compiled once for its three runs; Brax's own evaluator
    # compiled it twice on this jax (OnceCompiledEvaluator in mjx_grasp/compat.py).
    assert summary["compiled"]["jit(evaluate)"]["count"] == 1, summary["compiled"]
    ckpt = training.latest_checkpoint(run_dir)
    assert ckpt is not None and int(ckpt.name) == result.final_step


def test_a_finished_run_replays_its_final_policy_in_cpu_mujoco(tiny_run):
    # The evaluations run in MJX; the run's end also exports policy.npz from its newest checkpoint
    # and replays that file on the training task in C MuJoCo, where users will run it.
    run_dir, result = tiny_run
    replay = result.summary["cpu_replay"]
    assert replay["env_steps"] == result.final_step
    assert replay["episodes"] == training.PPOConfig.cpu_replay_episodes == 10
    assert 0 <= replay["successes"] <= 10
    assert replay["success_rate"] == replay["successes"] / 10
    from mjx_grasp.policy_file import NumpyPolicy

    policy = NumpyPolicy.load(run_dir / "policy.npz")
    assert policy.metadata["training"]["env_steps"] == result.final_step
    assert policy.metadata["task_config"]["episode_length"] == 20  # the run's task


def test_resume_continues_the_step_count(tiny_run, tmp_path):
    from mjx_grasp import NumpyPolicy, policy_file

    run_dir, first = tiny_run
    # as `train.py --resume RUN_DIR --num_timesteps 240` does
    result = training.train(run_dir, resume=True, show_progress=False, num_timesteps=240)
    assert result.final_step >= 240
    saved, _ = training.load_run_config(run_dir)  # the new budget is the run's, for a later resume
    assert (saved.ppo.num_timesteps, saved.ppo.num_evals) == (240, 4)
    later = [r for r in _records(run_dir) if r["kind"] == "eval" and r["step"] > first.final_step]
    assert later and min(r["step"] for r in later) > first.final_step
    steps = sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir())
    # The first run's checkpoints stay; the resumed run's are numbered on from its last one,
    # as far apart as the first run's (the same compiled epoch).
    assert first.final_step in steps and steps[-1] == result.final_step > first.final_step
    assert len(set(np.diff([0, *steps]))) == 1, steps
    # summary.json describes the run as a whole, its legs inside
    whole = json.loads((run_dir / "summary.json").read_text())
    assert [leg["start_step"] for leg in whole["legs"]] == [0, first.final_step]
    assert whole["final_step"] == result.final_step
    assert whole["wall_s"] == pytest.approx(sum(leg["wall_s"] for leg in whole["legs"]))
    # Each leg writes its own summary, and a policy file exported from a checkpoint carries the
    # summary of the leg that saved it (the last checkpoint of the first leg is the resumed start).
    assert json.loads((run_dir / f"summary-from-{first.final_step}.json").read_text())[
        "final_step"] == result.final_step
    for step, leg_start in ((first.final_step, 0), (result.final_step, first.final_step)):
        path = training.export_run(run_dir / "checkpoints" / f"{step:012d}", tmp_path / "p.npz")
        assert NumpyPolicy.load(path).metadata["training"]["summary"]["start_step"] == leg_start


def test_a_resumed_run_keeps_its_evaluation_spacing():
    """The CPU preset (2M steps, 20 evaluations, 2,560 env steps an iteration) evaluates every
    102,400 steps; resumed at 1,024,000 it trains 10 more epochs of exactly that size (the
    program compiled before), not 976,000 steps over 10 evaluations (97,600 apart)."""
    cpu = training.PPOConfig(num_timesteps=2_000_000, num_evals=20, num_envs=32, batch_size=32,
                             num_minibatches=8)
    assert training.eval_interval(cpu) == 102_400
    assert training.epochs_left(102_400, 1_024_000, 2_000_000) == 10
    assert training.epochs_left(102_400, 1_945_600, 2_000_000) == 1  # one more, however short
    # The GPU default's first leg: 25 epochs of 25 iterations of 163,840 steps (>= 100M in all).
    gpu = training.PPOConfig(num_timesteps=100_000_000, num_evals=25)
    assert training.eval_interval(gpu) == 25 * 163_840
    assert training.epochs_left(training.eval_interval(gpu), 0, 100_000_000) == 25


def test_a_raised_budget_keeps_the_evaluation_spacing():
    """--resume with a larger --num_timesteps adds evaluations in proportion (saved in its
    config.json), and the resumed leg trains whole epochs of the spacing planned at the start:
    a 3M-step run with 30 evaluations (every 102,400 steps) raised to 4,096,000 at 2,867,200 has
    12 epochs left."""
    ppo = training.PPOConfig(num_timesteps=3_000_000, num_evals=30, num_envs=32, batch_size=32,
                             num_minibatches=8)
    raised = training.with_budget(ppo, 4_096_000)
    assert (raised.num_timesteps, raised.num_evals) == (4_096_000, 41)
    assert training.eval_interval(ppo) == 102_400
    assert training.epochs_left(102_400, 2_867_200, 4_096_000) == 12
    assert training.with_budget(ppo, 50_000).num_evals == 1  # at least one


def test_a_run_saved_before_the_normaliser_floor_resumes_without_it(tmp_path):
    """A config.json without obs_std_floor / obs_clip (older runs) is read as what it trained with:
    Brax's normalisation, no floor, no clip; a new run's config keeps its own."""
    saved = {"task": default_config().to_dict(),
             "ppo": dataclasses.asdict(training.PPOConfig(num_envs=8))}
    (tmp_path / "new").mkdir()
    (tmp_path / "new" / "config.json").write_text(json.dumps(saved))
    config, _ = training.load_run_config(tmp_path / "new")
    assert (config.ppo.obs_std_floor, config.ppo.obs_clip) == (0.01, 10.0)
    for key in ("obs_std_floor", "obs_clip"):
        del saved["ppo"][key]
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "config.json").write_text(json.dumps(saved))
    config, _ = training.load_run_config(tmp_path / "old")
    assert (config.ppo.obs_std_floor, config.ppo.obs_clip, config.ppo.num_envs) == (0.0, None, 8)


def test_fine_tune_starts_from_the_given_params(tiny_run, tmp_path, monkeypatch):
    run_dir, _ = tiny_run
    start_params, start_ckpt = training.load_params(run_dir)
    # paths as a user types them, relative to where they are
    monkeypatch.chdir(tmp_path)
    result = training.train("ft", tiny_config(object_offset=(0.0, 0.1)),
                            init_from=os.path.relpath(run_dir), show_progress=False)
    saved = json.loads((tmp_path / "ft" / "config.json").read_text())
    assert saved["restored_from"] == str(start_ckpt)
    assert saved["task"]["object_offset"] == [0.0, 0.1]
    params, _ = training.load_params(tmp_path / "ft")
    # The normaliser carried on from the checkpoint: it has seen more observations than this
    # short run alone gave it.
    assert _observations_counted(params[0]) > _observations_counted(start_params[0]) > 0
    assert result.final_step >= 120


def test_a_fine_tune_from_a_checkpoint_can_start_recounted_with_a_set_std_and_fresh_values(
        tiny_run, tmp_path):
    """`--init-from CHECKPOINT --init_normaliser_count 10**12`: the checkpoint's mean and std, as
    if from 10**12 observations, so that the new task's observations hardly move them; the
    policy and value params are the checkpoint's. With `--init_policy_std 0.3` as well, the
    policy's means are the checkpoint's and its std is 0.3 for every action; with
    `--fresh_value_network true`, the value network starts from Brax's initialisation instead of
    the checkpoint's (whose values were learnt on the old task)."""
    from mjx_grasp import task
    from mjx_grasp.policy_file import MIN_STD

    run_dir, _ = tiny_run
    (norm, policy, value, *_), _ = training.load_params(run_dir)
    ppo = override(training.PPOConfig(), {**TINY_PPO, "init_normaliser_count": 10**12})
    start_norm, start_policy, start_value = training.checkpoint_params(
        training.latest_checkpoint(run_dir), ppo)
    np.testing.assert_array_equal(start_norm.mean, norm.mean)
    np.testing.assert_allclose(start_norm.std, norm.std, rtol=1e-6)
    for started, saved in ((start_policy, policy), (start_value, value)):
        jax.tree_util.tree_map(np.testing.assert_array_equal, started, saved)

    # lr 1e-9: what the fine-tune saves at its end is where it started
    ppo = override(ppo, {"init_policy_std": 0.3, "fresh_value_network": True,
                         "learning_rate": 1e-9})
    config = training.RunConfig(task=tiny_config(object_offset=(0.0, 0.1)).task, ppo=ppo)
    training.train(tmp_path / "ft", config, init_from=run_dir, show_progress=False)
    (after, after_policy, after_value, *_), _ = training.load_params(tmp_path / "ft")
    assert 10**12 < _observations_counted(after) < 10**12 + 10**4  # its own observations added
    # The cube moved 10 cm, yet no mean moved by more than 1e-6.
    np.testing.assert_allclose(after.mean, norm.mean, atol=1e-6)
    n = task.ACTION_SIZE
    last, saved_last = after_policy["params"]["hidden_2"], policy["params"]["hidden_2"]
    np.testing.assert_allclose(last["kernel"][:, :n], saved_last["kernel"][:, :n], atol=1e-5)
    np.testing.assert_allclose(last["bias"][:n], saved_last["bias"][:n], atol=1e-5)
    np.testing.assert_allclose(np.logaddexp(np.asarray(last["bias"][n:]), 0.0) + MIN_STD, 0.3,
                               rtol=1e-4)
    assert np.all(np.abs(np.asarray(last["kernel"][:, n:])) < 1e-5)
    # the same shapes, other weights: the value network was not restored
    leaves = zip(jax.tree_util.tree_leaves(after_value), jax.tree_util.tree_leaves(value))
    assert all(a.shape == b.shape for a, b in leaves)
    assert not np.allclose(after_value["params"]["hidden_0"]["kernel"],
                           value["params"]["hidden_0"]["kernel"], atol=1e-3)


def test_fine_tune_from_a_policy_file_starts_from_its_network_and_normaliser(tmp_path):
    """`--init-from FILE.npz` (e.g. from `train.py imitate`): the policy network and observation
    normaliser are the file's, the value network starts fresh. At learning rate 1e-9 the run ends
    where it started."""
    from mjx_grasp import NumpyPolicy

    imitated = ROOT / "policies" / "panda_lift_imitation.npz"
    file_policy = NumpyPolicy.load(imitated)
    config = tiny_config()
    config = dataclasses.replace(config, ppo=dataclasses.replace(config.ppo, learning_rate=1e-9))
    training.train(tmp_path / "ft", config, init_from=imitated, show_progress=False)
    saved = json.loads((tmp_path / "ft" / "config.json").read_text())
    assert saved["restored_from"] == str(imitated)
    (normaliser, policy, _), _ = training.load_params(tmp_path / "ft")
    layers = [policy["params"][f"hidden_{i}"] for i in range(3)]
    for layer, kernel, bias in zip(layers, file_policy.kernels, file_policy.biases):
        np.testing.assert_allclose(layer["kernel"], kernel, atol=1e-5)
        np.testing.assert_allclose(layer["bias"], bias, atol=1e-5)
    # Brax kept updating the statistics, from the file's as if it had seen 1M observations
    np.testing.assert_allclose(normaliser.mean, file_policy.obs_mean, atol=1e-3)
    np.testing.assert_allclose(normaliser.std, file_policy.obs_std, rtol=0.01, atol=1e-4)


def test_brax_s_other_ppo_settings_reach_its_trainer(tmp_path):
    """The adaptive-KL learning rate moves away from the configured one, inside its bounds; the
    value-loss clip is accepted on the way through. Staggered episodes (wrappers.py) reach the
    training envs: their first episodes end early, the evaluation's last the whole 20 steps, as
    the training episodes' logs (log_training_episodes) between evaluations show."""
    config = tiny_config()
    config = dataclasses.replace(config, ppo=dataclasses.replace(
        config.ppo, learning_rate=1e-3, learning_rate_schedule="adaptive_kl", desired_kl=1e-6,
        learning_rate_min=1e-5, learning_rate_max=1e-2, clipping_epsilon_value=0.2,
        stagger_episodes=True, log_training_episodes=True))
    training.train(tmp_path / "kl", config, show_progress=False)
    records = _records(tmp_path / "kl")
    assert [r for r in records if r["kind"] == "train"], "training episodes between evaluations"
    rates = [r["training/learning_rate"] for r in records if "training/learning_rate" in r]
    # (float32, averaged over the minibatches of a log interval)
    assert rates and all(1e-5 * 0.999 <= rate <= 1e-2 * 1.001 for rate in rates), rates
    assert any(abs(rate - 1e-3) > 1e-6 for rate in rates), rates
    train_lengths = [r["episode/length"] for r in records if "episode/length" in r]
    assert train_lengths and train_lengths[0] < 20, train_lengths  # in lockstep: 20.0
    assert all(r["eval/avg_episode_length"] == 20 for r in records if r["kind"] == "eval")


def test_a_policy_file_s_std_can_be_set_for_the_fine_tune():
    """`--init_policy_std 0.3`: the same means, every action's Gaussian std 0.3 (pre-tanh) whatever
    the observation (the imitation file's is 0.05, too narrow for PPO's first updates: README)."""
    from mjx_grasp import task
    from mjx_grasp.policy_file import MIN_STD

    imitated = ROOT / "policies" / "panda_lift_imitation.npz"
    _, params = training.policy_file_params(imitated, training.PPOConfig(init_policy_std=0.3))
    _, as_filed = training.policy_file_params(imitated, training.PPOConfig())
    last, filed = params["params"]["hidden_2"], as_filed["params"]["hidden_2"]
    n = task.ACTION_SIZE
    np.testing.assert_array_equal(last["kernel"][:, :n], filed["kernel"][:, :n])
    np.testing.assert_array_equal(last["bias"][:n], filed["bias"][:n])
    assert not np.any(last["kernel"][:, n:])
    std = np.logaddexp(np.asarray(last["bias"][n:]), 0.0) + MIN_STD
    np.testing.assert_allclose(std, 0.3, rtol=1e-5)
    assert not np.any(filed["kernel"][:, n:])  # the file's own: 0.05 everywhere
    np.testing.assert_allclose(np.logaddexp(np.asarray(filed["bias"][n:]), 0.0) + MIN_STD, 0.05,
                               rtol=1e-4)


def test_a_policy_file_s_normaliser_counts_as_many_observations_as_asked():
    """`--init_normaliser_count`: Brax's running statistics start at the file's mean and std as if
    they had seen that many observations (10**12 takes both 32-bit halves of Brax's count)."""
    from mjx_grasp import NumpyPolicy

    imitated = ROOT / "policies" / "panda_lift_imitation.npz"
    file_policy = NumpyPolicy.load(imitated)
    for count in (1_000_000, 10**12):
        state, _ = training.policy_file_params(
            imitated, training.PPOConfig(init_normaliser_count=count))
        assert _observations_counted(state) == count
        np.testing.assert_allclose(state.mean, file_policy.obs_mean)
        # Welford's sum of squared deviations: what gives back the file's std at this count
        np.testing.assert_allclose(np.sqrt(np.asarray(state.summed_variance) / count),
                                   file_policy.obs_std, rtol=1e-5)


def test_a_stop_request_ends_the_run_after_the_epoch_in_flight(tmp_path):
    # What train.py's SIGTERM handler does: the run ends between epochs, not inside one, with that
    # epoch's checkpoint and the run's summary written.
    training.request_stop()
    with pytest.raises(KeyboardInterrupt):
        training.train(tmp_path / "stopped", tiny_config(), show_progress=False)
    summary = json.loads((tmp_path / "stopped" / "summary.json").read_text())
    # the first of two epochs (2 x 40-step updates), short of the 120 steps asked for
    assert summary["interrupted"] and summary["final_step"] == 80
    assert "cpu_replay" not in summary and not (tmp_path / "stopped" / "policy.npz").exists()
    assert int(training.latest_checkpoint(tmp_path / "stopped").name) == 80
    evals = [r for r in _records(tmp_path / "stopped") if r["kind"] == "eval"]
    assert [r["step"] for r in evals] == [0]  # the stopped epoch's evaluation was skipped
    assert not training.stop_requested()  # the next run starts afresh


def test_sigterm_is_acted_on_while_the_main_thread_is_held_outside_python(tmp_path):
    # train.py's SIGTERM handling. A jitted epoch holds the main thread in XLA for minutes, where no
    # Python signal handler can run. Here the main thread waits in a read that never returns, with
    # SIGTERM blocked in it, so that the signal lands in another thread and the Python-level handler
    # never runs. The first SIGTERM asks for a stop (acted on between epochs), a second one a while
    # later ends the process at once; one right after the first (as GNU timeout sends its signal to
    # the process and then to its group) is the same request.
    import signal
    import time

    from mjx_grasp.cli import train as cli

    code = ("import os, signal, sys; from mjx_grasp import runtime; runtime.configure(); "
            "from mjx_grasp.cli import train as cli; "
            "cli.stop_on_sigterm(sys.argv[1]); "
            "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM}); "
            "print('ready', flush=True); r, w = os.pipe(); os.read(r, 1)")
    child = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(signal.SIGTERM)
        time.sleep(0.2)  # apart enough to be received as two, within SAME_SIGTERM_S
        child.send_signal(signal.SIGTERM)  # the same request
        time.sleep(cli.SAME_SIGTERM_S)
        assert child.poll() is None  # the first one only asks
        child.send_signal(signal.SIGTERM)
        assert child.wait(timeout=20) == 143
    finally:
        child.kill()
    err = [line for line in child.stderr.read().splitlines() if line.startswith("train.py:")]
    assert len(err) == 2
    assert err[0].startswith("train.py: stop requested (SIGTERM); ending after the epoch in flight")
    # no checkpoint in tmp_path, so no --resume line to follow
    assert err[1] == (f"train.py: stopped (second SIGTERM); outputs are in {tmp_path}; "
                      "no checkpoint was saved yet")


def test_a_stopped_run_names_resume_only_once_it_has_a_checkpoint(tmp_path):
    from mjx_grasp.cli import train as cli

    assert cli.resume_hint(tmp_path) == "no checkpoint was saved yet"
    step = tmp_path / "checkpoints" / "000000051200"
    step.mkdir(parents=True)
    # a step folder without Brax's network config is not (yet) a checkpoint
    assert cli.resume_hint(tmp_path) == "no checkpoint was saved yet"
    (step / "ppo_network_config.json").write_text("{}")
    assert cli.resume_hint(tmp_path) == f"continue with: python train.py --resume {tmp_path}"


def test_device_put_replicated_for_brax_on_this_jax():
    tree = {"w": np.arange(6.0).reshape(2, 3), "n": np.int32(3)}
    out = compat.device_put_replicated(tree, jax.local_devices())
    assert out["w"].shape == (jax.local_device_count(), 2, 3)
    np.testing.assert_array_equal(np.asarray(out["w"][0]), tree["w"])
    assert out["n"].dtype == np.int32 and not out["w"].weak_type


def test_the_once_compiled_evaluator_measures_what_brax_s_does_also_in_the_background():
    from brax.envs.wrappers import training as brax_wrappers
    from brax.training import acting
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks

    from mjx_grasp.env import PandaLift

    env = brax_wrappers.wrap(PandaLift(tiny_config(episode_length=3).task), episode_length=3)
    nets = ppo_networks.make_ppo_networks(env.observation_size, env.action_size)
    params = (running_statistics.init_state(specs.Array((env.observation_size,), np.float32)),
              nets.policy_network.init(jax.random.PRNGKey(0)))
    metrics = []
    ours = compat._once_compiled_evaluator()
    for evaluator_class, in_background in ((acting.Evaluator, False), (ours, False), (ours, True)):
        with compat.first_evaluation_in_background(in_background):
            evaluator = evaluator_class(
                env, lambda p: ppo_networks.make_inference_fn(nets)(p, deterministic=True),
                num_eval_envs=2, episode_length=3, action_repeat=1, key=jax.random.PRNGKey(1))
        first = evaluator.run_evaluation(params, {})
        # in the background: a stand-in that Brax passes on, then the same metrics
        assert isinstance(first, compat.PendingEvaluation) == in_background
        metrics.append(first.result() if in_background else first)
        if in_background:  # the second evaluation is Brax's again, after the first
            second = evaluator.run_evaluation(params, {})
            assert not isinstance(second, compat.PendingEvaluation)
            assert second["eval/walltime"] > first.result()["eval/walltime"]
    brax_metrics = metrics[0]
    for mine in metrics[1:]:
        assert brax_metrics.keys() == mine.keys()
        for name in brax_metrics:
            if not any(word in name for word in ("time", "sps")):
                np.testing.assert_allclose(mine[name], brax_metrics[name], rtol=1e-6,
                                           err_msg=name)


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "train.py", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("args, message", [
    (["--num_envs", "0"], "num_envs must be positive"),
    (["--num_envs", "6", "--batch_size", "4", "--num_minibatches", "2"], "must be a multiple of num_envs"),
    (["--num_envs", "many"], "num_envs: expected int"),
    (["--task.object", "banana"], "unknown object 'banana'"),
    (["--task.objects", "cube,banana"], "unknown object 'banana'"),
    (["--task.objects", "cube,cylinder", "--task.object_xml", "mine.xml"], "cannot be combined"),
    (["--task.reward.nope", "1"], "unrecognized arguments"),
    (["--eval_action_rule", "median"], "eval_action_rule must be tanh_mean or squashed_mean"),
    (["--learning_rate_schedule", "cosine"], "learning_rate_schedule must be none or adaptive_kl"),
    (["--init_policy_std", "0.3"], "policy's std starts: it needs --init-from"),
    (["--fresh_value_network", "true"], "value network starts: it needs --init-from"),
    (["--init_normaliser_count", "5"], "needs --init-from"),
    (["--init_normaliser_count", "0"], "init_normaliser_count must be in [1, 2**63)"),
    (["--obs_std_floor", "-0.1"], "obs_std_floor must be 0 or more"),
    (["--obs_clip", "0"], "obs_clip must be positive"),
    (["--cpu_replay_episodes", "-1"], "cpu_replay_episodes must be 0 or more"),
    (["--task.reward.lift_ramp_height", "-0.05"], "task.reward.lift_ramp_height must be 0 or more"),
    (["--task.reward.vel_divisor", "0"], "task.reward.vel_divisor must be positive"),
    (["--task.joint_noise", "1.5"], "task.joint_noise must be a fraction in [0, 1]"),
    (["--task.object_xy_range", "0.1"], "task.object_xy_range must be two ranges"),
    (["--init-from", "missing.npz"], "policy file not found"),
    (["--init-from", str(ROOT / "policies" / "panda_lift_imitation.npz"),
      "--policy_hidden_layer_sizes", "32,32"], "is not the run's"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, args, message, train_py_in_process):
    code, err = train_py_in_process(["--run-dir", tmp_path / "run", *args])
    assert code == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "run").exists()  # refused before anything was made or compiled


def test_a_bad_argument_to_the_train_py_process_is_one_line_and_exit_2(tmp_path):
    out = _cli("--run-dir", str(tmp_path / "run"), "--num_envs", "0")
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == "train.py: error: num_envs must be positive, got 0"
    assert not (tmp_path / "run").exists()


def test_export_command_writes_the_policy_file_and_says_only_that(tiny_run, tmp_path):
    from mjx_grasp import NumpyPolicy

    run_dir, _ = tiny_run
    out = _cli("export", str(run_dir), "-o", str(tmp_path / "p.npz"))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines() == [f"wrote {tmp_path / 'p.npz'}"]
    policy = NumpyPolicy.load(tmp_path / "p.npz")
    assert policy(np.zeros(policy.observation_size)).shape == (policy.action_size,)


def _fake_run(run_dir, evals, checkpoints):
    """A run directory with eval records {step: success} and empty checkpoint folders."""
    run_dir.mkdir()
    lines = [json.dumps({"kind": "eval", "step": step, "eval/episode_success_delta": rate})
             for step, rate in evals]
    lines.insert(1, json.dumps({"kind": "train", "step": 5, "episode/sum_reward": 1.0}))
    (run_dir / "metrics.jsonl").write_text("\n".join(lines) + '\n{"kind": "ev')  # a cut-off line
    for step in checkpoints:
        folder = run_dir / "checkpoints" / f"{step:012d}"
        folder.mkdir(parents=True)
        (folder / "ppo_network_config.json").write_text("{}")
    return run_dir


def test_the_best_checkpoint_is_the_evaluated_one_that_succeeded_most(tmp_path):
    # Brax saves an epoch's params, then evaluates them at the same step: checkpoint N's success
    # rate is the eval record at step N. The start (step 0) has no checkpoint of its own, and a
    # run stopped after a save has a checkpoint with no evaluation: neither can be the best.
    run_dir = _fake_run(tmp_path / "run",
                        evals=[(0, 1.0), (100, 0.5), (200, 0.75), (300, 0.25), (400, 0.75)],
                        checkpoints=[100, 200, 300, 400, 500])
    found = training.evaluated_checkpoints(run_dir)
    assert [(step, rate) for step, rate, _ in found] == [
        (100, 0.5), (200, 0.75), (300, 0.25), (400, 0.75)]
    step, rate, path = training.best_checkpoint(run_dir)
    assert (step, rate) == (400, 0.75)  # the latest of the two at 75%
    assert path == (run_dir / "checkpoints" / "000000000400").resolve()
    # A resumed run evaluates its start again: the later measurement of a step counts.
    with open(run_dir / "metrics.jsonl", "a") as f:
        f.write("\n" + json.dumps({"kind": "eval", "step": 400, "eval/episode_success_delta": 0.5}))
    assert training.best_checkpoint(run_dir)[:2] == (200, 0.75)
    assert training.best_checkpoint(_fake_run(tmp_path / "none", [(0, 1.0)], [100])) is None


def test_a_resumed_log_starts_after_a_line_cut_short(tmp_path):
    # A run killed mid-write leaves a last line with no end; the resumed run's first record
    # must not join it (it would be lost to every later read).
    run_dir = _fake_run(tmp_path / "run", evals=[(0, 0.5), (100, 0.75)], checkpoints=[100])
    logger = training.RunLogger(run_dir, total_steps=300, step_offset=100, show_progress=False)
    logger.log("eval", 100, {"eval/episode_success_delta": 1.0})
    logger.close()
    steps = [(r["kind"], r["step"]) for r in training.read_metrics(run_dir)]
    assert steps == [("eval", 0), ("train", 5), ("eval", 100), ("eval", 200)]


def test_export_best_writes_the_checkpoint_that_succeeded_most(tiny_run, tmp_path):
    import shutil

    from mjx_grasp import NumpyPolicy

    run_dir = shutil.copytree(tiny_run[0], tmp_path / "run")
    summary = json.loads((run_dir / "summary.json").read_text())
    # the best of the checkpoints there were when it was written (the latest of equals); a test
    # of resume may have trained the run on since
    then = [f for f in training.evaluated_checkpoints(run_dir) if f[0] <= summary["final_step"]]
    assert summary["best_eval"]["step"] == max(then, key=lambda f: (f[1], f[0]))[0]
    # Make its first evaluated checkpoint the best one: the export follows the metrics.
    records = _records(run_dir)
    first = min(step for step, _, _ in training.evaluated_checkpoints(run_dir))
    for r in records:
        if r["kind"] == "eval":
            r["eval/episode_success_delta"] = 0.9 if r["step"] == first else 0.1
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    out = _cli("export", str(run_dir), "--best", "-o", str(tmp_path / "best.npz"))
    assert out.returncode == 0, out.stderr
    meta = NumpyPolicy.load(tmp_path / "best.npz").metadata["training"]
    assert (meta["env_steps"], meta["eval_success"]) == (first, 0.9)
    assert first < int(training.latest_checkpoint(run_dir).name)  # not the newest (plain export's)
    out = _cli("export", str(tmp_path), "--best", "-o", str(tmp_path / "none.npz"))
    assert out.returncode == 2 and "no checkpoint of this run directory has an evaluation" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and not (tmp_path / "none.npz").exists()


def test_resume_without_a_checkpoint_is_refused(tmp_path):
    out = _cli("--resume", str(tmp_path))
    assert out.returncode == 2 and "not a run directory" in out.stderr
    (tmp_path / "config.json").write_text(json.dumps({"task": {}, "ppo": {}}))
    out = _cli("--resume", str(tmp_path))
    assert out.returncode == 2 and "has no checkpoint to resume from" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_a_budget_already_spent_is_refused_and_the_run_keeps_its_own(tiny_run, tmp_path):
    import shutil

    run_dir = shutil.copytree(tiny_run[0], tmp_path / "run")
    before = (run_dir / "config.json").read_text()
    out = _cli("--resume", str(run_dir), "--num_timesteps", "100")
    assert out.returncode == 2 and "raise --num_timesteps to go on" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert (run_dir / "config.json").read_text() == before


def test_training_spreads_envs_over_several_devices(tmp_path):
    """Two virtual CPU devices stand in for two GPUs: Brax pmaps the envs over both."""
    import os

    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
    run = tmp_path / "two"
    out = subprocess.run(
        [sys.executable, "train.py", "--run-dir", str(run), "--no-progress", "--num_envs", "4",
         "--batch_size", "4", "--num_minibatches", "2", "--unroll_length", "5",
         "--num_timesteps", "40", "--num_evals", "1", "--num_eval_envs", "2",
         "--task.episode_length", "10"],
        cwd=ROOT, capture_output=True, text=True, timeout=900, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    saved = json.loads((run / "config.json").read_text())
    assert saved["devices"] == ["cpu", "cpu"]
    assert json.loads((run / "summary.json").read_text())["final_step"] >= 40
    # num_envs must split evenly over the devices: refused before compiling.
    out = subprocess.run([sys.executable, "train.py", "--run-dir", str(tmp_path / "odd"),
                          "--num_envs", "3", "--batch_size", "3", "--num_minibatches", "1"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 2 and "must divide evenly over 2 devices" in out.stderr


def test_squashed_mean_evaluation_acts_as_the_exported_file_does(tmp_path):
    """--eval_action_rule squashed_mean: Brax's deterministic inference (what evaluations run) gives
    the squashed Gaussian's mean, the same action the policy file computes under that rule."""
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks

    from mjx_grasp import NumpyPolicy, policy_file, task

    ppo = training.PPOConfig(eval_action_rule="squashed_mean")
    nets = training.network_factory(ppo)(task.OBSERVATION_SIZE, task.ACTION_SIZE,
                                         preprocess_observations_fn=running_statistics.normalize)
    k1, k2 = jax.random.split(jax.random.PRNGKey(7))
    norm = running_statistics.init_state(specs.Array((task.OBSERVATION_SIZE,), np.float32))
    params = (norm, nets.policy_network.init(k1), nets.value_network.init(k2))
    obs = np.random.default_rng(8).normal(0, 2, (16, task.OBSERVATION_SIZE)).astype(np.float32)
    evaluated, _ = ppo_networks.make_inference_fn(nets)(params, deterministic=True)(obs, k1)
    path = policy_file.export_params(tmp_path / "p.npz", params, default_config(),
                                     action_rule=ppo.eval_action_rule,
                                     obs_std_floor=ppo.obs_std_floor, obs_clip=ppo.obs_clip)
    policy = NumpyPolicy.load(path)
    assert policy.action_rule == "squashed_mean"
    np.testing.assert_allclose(policy(obs), np.asarray(evaluated), atol=1e-5)
    # and not tanh of the mean, which the default rule evaluates
    assert np.abs(policy.with_action_rule("tanh_mean")(obs) - np.asarray(evaluated)).max() > 1e-2


def test_mean_training_speed_counts_only_the_legs_own_steps():
    # a resumed leg from step 200 whose last evaluation, at step 1,200, came after 4 s of training
    assert training.mean_training_speed({"step": 1200, "training/walltime": 4.0}, 200) == 250.0
    # no evaluation since training began (only the one before it, which has no training time)
    assert training.mean_training_speed({"step": 200}, 200) is None
    assert training.mean_training_speed({}, 0) is None
