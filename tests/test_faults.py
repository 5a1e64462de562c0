"""Faults: damaged files are caught, NaNs never reach the params, outputs are whole, every refusal
is one line, and a run stopped at any point can be resumed or its directory reused."""

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from mjx_grasp import files, policy_file, training
from mjx_grasp.config import default_config, override

ROOT = Path(__file__).resolve().parent.parent
TINY_PPO = dict(num_envs=4, batch_size=4, num_minibatches=2, unroll_length=5, num_timesteps=120,
                num_evals=2, num_eval_envs=2, cpu_replay_episodes=0)


def tiny_config(**ppo_changes):
    task = override(default_config(), {"episode_length": 20})
    return training.RunConfig(task=task, ppo=override(training.PPOConfig(),
                                                      {**TINY_PPO, **ppo_changes}))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished tiny run with checkpoints at 80 and 160."""
    run_dir = tmp_path_factory.mktemp("faults") / "run"
    training.train(run_dir, tiny_config(), show_progress=False)
    return run_dir


def _copy(run_dir, tmp_path):
    shutil.copytree(run_dir, tmp_path / "run")
    return tmp_path / "run"


def _cli(*args, cwd=ROOT, timeout=600):
    return subprocess.run([sys.executable, "train.py", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _data_files(checkpoint: Path):
    return sorted(p for p in (checkpoint / "d").rglob("*") if p.is_file())


def test_the_same_seed_on_cpu_trains_bit_identical_params(run, tmp_path):
    # again with the first evaluation before the first epoch instead of beside it: the same run
    training.train(tmp_path / "again", tiny_config(first_eval_in_background=False),
                   show_progress=False)
    (first, _) = training.load_params(run)
    (again, _) = training.load_params(tmp_path / "again")
    for a, b in zip(jax.tree_util.tree_leaves(first), jax.tree_util.tree_leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    def evaluations(run_dir):
        return [(r["step"], r["eval/episode_reward"]) for r in training.read_metrics(run_dir)
                if r["kind"] == "eval"]
    assert evaluations(run) == evaluations(tmp_path / "again")
    assert [step for step, _ in evaluations(run)] == [0, 80, 160]


def test_every_checkpoint_carries_a_checksum_that_its_params_match(run):
    for checkpoint in training.checkpoints(run):
        saved = json.loads((checkpoint / "mjx_grasp_checksum.json").read_text())
        assert saved["sha256"] == training.rundir.params_digest(training.checked_params(checkpoint))


def test_a_damaged_newest_checkpoint_is_skipped_with_one_line_and_export_uses_the_one_before(
        run, tmp_path):
    run_dir = _copy(run, tmp_path)
    newest = training.latest_checkpoint(run_dir)
    assert newest.name == "000000000160"
    for path in _data_files(newest):  # cut short: as a run killed while saving leaves it
        path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    out = _cli("export", run_dir, "-o", tmp_path / "p.npz")
    assert out.returncode == 0, out.stderr
    skipped = [line for line in out.stderr.splitlines() if "skipping checkpoint" in line]
    assert len(skipped) == 1 and "000000000160" in skipped[0]
    assert policy_file.NumpyPolicy.load(tmp_path / "p.npz").metadata["training"]["env_steps"] == 80


def test_bytes_changed_inside_a_checkpoint_are_caught_by_its_checksum(run, tmp_path):
    run_dir = _copy(run, tmp_path)
    newest = training.latest_checkpoint(run_dir)
    checksum = newest / "mjx_grasp_checksum.json"
    checksum.write_text(json.dumps({"sha256": "0" * 64}))  # the params no longer match it
    with pytest.raises(training.DamagedCheckpoint, match="do not match their checksum"):
        training.checked_params(newest)
    checksum.unlink()  # a run that writes checksums: a checkpoint without one was cut short
    with pytest.raises(training.DamagedCheckpoint, match="checksum is missing"):
        training.checked_params(newest)


def test_resume_goes_on_from_the_newest_whole_checkpoint_and_refuses_when_none_is(run, tmp_path):
    run_dir = _copy(run, tmp_path)
    for checkpoint in training.checkpoints(run_dir):
        (checkpoint / "mjx_grasp_checksum.json").write_text(json.dumps({"sha256": "bad"}))
    config_before = (run_dir / "config.json").read_bytes()
    out = _cli("--resume", run_dir, "--num_timesteps", "400")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("train.py: error: no checkpoint at")
    assert "all 2 are damaged" in out.stderr
    # nothing in the run directory was rewritten: no resume-N.json, config.json as it was
    assert (run_dir / "config.json").read_bytes() == config_before
    assert not list(run_dir.glob("resume-*.json"))
    # with the older one whole again, prepare_run (what --resume checks first) picks it
    older = training.checkpoints(run_dir)[0]
    (older / "mjx_grasp_checksum.json").write_text(json.dumps(
        {"sha256": training.rundir.params_digest(_load(older))}))
    _, start, restore = training.prepare_run(run_dir, resume=True, num_timesteps=400)
    assert (start, restore) == (80, older)


def _load(checkpoint):
    from brax.training.agents.ppo import checkpoint as ppo_checkpoint

    return ppo_checkpoint.load(checkpoint)


def _write_npz(path, changes):
    with np.load(ROOT / "policies" / "panda_lift.npz") as z:
        arrays = dict(z.items())
    arrays.update(changes)
    np.savez(path, **arrays)
    return path


def test_a_policy_file_whose_weights_changed_is_refused_in_one_line(tmp_path):
    with np.load(ROOT / "policies" / "panda_lift.npz") as z:
        kernel = z["kernel_1"].copy()
    kernel[3, 4] += 9.4  # same size, other weights: the checksum no longer matches
    path = _write_npz(tmp_path / "changed.npz", {"kernel_1": kernel})
    out = subprocess.run([sys.executable, "eval.py", "--policy", path, "--trials", "1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "damaged: its arrays do not match their checksum" in out.stderr


def test_a_policy_file_with_a_nan_weight_is_refused_by_eval_init_from_and_export(tmp_path):
    with np.load(ROOT / "policies" / "panda_lift.npz") as z:
        kernel = z["kernel_0"].copy()
    kernel[0, 0] = np.nan
    path = _write_npz(tmp_path / "nan.npz", {"kernel_0": kernel})
    with np.load(path) as z:  # a file written without its checksum, as before it existed
        arrays = {k: v for k, v in z.items() if k != "sha256"}
    np.savez(path, **arrays)
    out = subprocess.run([sys.executable, "eval.py", "--policy", path, "--json"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and not out.stdout
    assert "non-finite weights (NaN or inf) in kernel_0" in out.stderr
    with pytest.raises(training.ConfigError, match="non-finite"):
        training.policy_file_params(path, training.PPOConfig())
    params = (arrays["obs_mean"], arrays["kernel_0"])
    with pytest.raises(policy_file.PolicyFileError, match="not written: non-finite"):
        policy_file.write(tmp_path / "out.npz", {"obs_mean": params[0], "kernel_0": params[1]},
                          "relu", {})
    assert not (tmp_path / "out.npz").exists()


def test_non_finite_training_stops_the_run_before_anything_non_finite_is_saved(
        run, tmp_path, monkeypatch):
    """The finished run resumed with a NaN reward from step 15 of each episode on: the losses
    and the params turn NaN in the first epoch; the run stops with one line naming the last good
    checkpoint (160, the run's own), and no checkpoint, summary or policy file it wrote holds a
    NaN."""
    import jax.numpy as jp

    from mjx_grasp.env import PandaLift

    run_dir = _copy(run, tmp_path)
    real_step = PandaLift.step

    def poisoned(self, state, action):
        out = real_step(self, state, action)
        return out.replace(reward=jp.where(out.pipeline_state.time > 0.06, jp.nan, out.reward))

    monkeypatch.setattr(PandaLift, "step", poisoned)
    with pytest.raises(training.Diverged, match="last good checkpoint is .*000000000160") as caught:
        training.train(run_dir, resume=True, num_timesteps=400, show_progress=False)
    assert "\n" not in str(caught.value)
    assert [c.name for c in training.checkpoints(run_dir)] == ["000000000080", "000000000160"]
    for checkpoint in training.checkpoints(run_dir):
        training.checked_params(checkpoint)  # each whole and finite
    for summary in run_dir.glob("summary*.json"):
        text = summary.read_text()
        assert "NaN" not in text and "Infinity" not in text, summary
    assert json.loads((run_dir / "summary.json").read_text())["failure"].startswith(
        "training diverged")
    assert not (run_dir / "policy.npz").exists()


class _FillingFile:
    """A file that takes `room` writes, then writes half of the next and fails, as a full disk."""

    def __init__(self, f, room: int):
        self.f, self.room = f, room

    def write(self, data):
        if self.room <= 0:
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise OSError(28, "No space left on device", self.f.name)
        self.room -= 1
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_a_full_disk_stops_the_run_in_one_line_and_keeps_whole_metrics_lines(
        run, tmp_path, monkeypatch):
    from mjx_grasp.training import progress

    run_dir = _copy(run, tmp_path)
    before = (run_dir / "metrics.jsonl").read_text().splitlines()
    real_init = progress.RunLogger.__init__

    def filling(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        self.jsonl = _FillingFile(self.jsonl, room=1)

    monkeypatch.setattr(progress.RunLogger, "__init__", filling)
    with pytest.raises(training.RunStopped, match="No space left on device") as caught:
        training.train(run_dir, resume=True, num_timesteps=400, show_progress=False)
    assert "\n" not in str(caught.value)
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == len(before) + 1 and all(json.loads(line) for line in lines)


@pytest.mark.parametrize("content, message", [
    ('{"ppo": 5}', "'ppo' must be an object of settings"),
    ('{"ppo": {"policy_hidden_layer_sizes": 64}}', "expected a list"),
    ('{"ppo": {"num_envs": 4.7}}', "expected a whole number"),
    ('{"ppo": {"num_envs": true}}', "expected a number"),
    ('{"ppo": {"learning_rate": "nan"}}', "expected a finite number"),
    ('{"ppo": {"learning_rate": Infinity}}', "expected a finite number"),
    ('{"task": {"reward": 5}}', "takes a mapping of its fields"),
    ('{"preset": 3}', "'preset' must be a name"),
])
def test_a_malformed_config_file_is_one_line_exit_2_and_writes_nothing(tmp_path, content, message,
                                                                      train_py_in_process):
    (tmp_path / "bad.json").write_text(content)
    code, err = train_py_in_process(
        ["--config", tmp_path / "bad.json", "--run-dir", tmp_path / "run"])
    assert code == 2, err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "run").exists()


def test_a_run_directory_that_cannot_be_written_is_refused_in_one_line(tmp_path):
    (tmp_path / "a_file").write_text("")
    out = _cli("--run-dir", tmp_path / "a_file" / "run", "--num_envs", "4", "--batch_size", "4",
               timeout=300)
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "cannot write the run's files" in out.stderr


def test_a_run_stopped_before_its_first_checkpoint_leaves_a_directory_a_new_run_reuses(tmp_path):
    stuck = tmp_path / "stuck"
    stuck.mkdir()
    (stuck / "config.json").write_text(json.dumps({"task": {}, "ppo": {}}))
    (stuck / "checkpoints").mkdir()
    config, start, restore = training.prepare_run(stuck, tiny_config())
    assert (start, restore) == (0, None)
    out = _cli("--resume", stuck, timeout=300)
    assert out.returncode == 2 and f"start it again with --run-dir {stuck}" in out.stderr


def test_a_file_is_replaced_whole_or_not_at_all(tmp_path):
    path = tmp_path / "summary.json"
    files.write_text(path, "old")

    def half_then_fail(tmp):
        tmp.write_text("ne")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        files.replace_with(path, half_then_fail)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_run_killed_hard_mid_run_resumes_to_its_end(tmp_path):
    """SIGKILL at the first checkpoint (the epoch after it in flight): --resume finishes the run."""
    run_dir = tmp_path / "killed"
    args = ["--run-dir", run_dir, "--no-progress", "--task.episode_length", "20",
            "--num_timesteps", "240", "--num_evals", "3", *[f"--{k}={v}" for k, v in TINY_PPO.items()
                                                           if k not in ("num_timesteps", "num_evals")]]
    proc = subprocess.Popen([sys.executable, "train.py", *map(str, args)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 500
    while time.time() < deadline and not training.checkpoints(run_dir) and proc.poll() is None:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert training.checkpoints(run_dir), "the run saved a checkpoint before it was killed"
    out = _cli("--resume", run_dir, "--no-progress")
    assert out.returncode == 0, out.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["final_step"] == 240
