"""Training across several processes (jax.distributed): two processes on loopback on this CPU."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--no-progress", "--task.episode_length", "20", "--num_envs", "4", "--batch_size", "4",
        "--num_minibatches", "2", "--unroll_length", "5",
        "--num_eval_envs", "2", "--cpu_replay_episodes", "0"]
LIMIT_S = 540  # each test's bound: a process that hangs fails the test instead


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One compile cache for the module's runs: the later ones reuse the first's programs."""
    return tmp_path_factory.mktemp("jax-cache")


def start(run_dir, cache, steps: int, resume: bool = False, extra: tuple = ()):
    port = free_port()
    env = {**os.environ, "MJX_GRASP_COMPILE_CACHE": str(cache)}
    # evaluations every 40 steps, whatever the budget: every run's epoch is the same program
    evals = ["--num_evals", str(max(1, steps // 40))]
    run = (["--resume", str(run_dir), "--no-progress"] if resume
           else ["--run-dir", str(run_dir), *TINY, *evals, *extra])
    return [subprocess.Popen(
        [sys.executable, "train.py", *run, "--num_timesteps", str(steps),
         "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for i in (0, 1)]


def finish(procs):
    deadline = time.time() + LIMIT_S
    outs = []
    for proc in procs:
        try:
            outs.append(proc.communicate(timeout=max(1, deadline - time.time())))
        except subprocess.TimeoutExpired:
            for p in procs:
                p.kill()
            pytest.fail(f"a process was still running after {LIMIT_S} s")
    return outs


def test_two_processes_train_evaluate_checkpoint_resume_and_end_with_the_same_params(tmp_path,
                                                                                   cache):
    run_dir = tmp_path / "run"
    procs = start(run_dir, cache, 120)
    outs = finish(procs)
    for proc, (_, err) in zip(procs, outs):
        assert proc.returncode == 0, err[-2000:]
    lead = json.loads((run_dir / "summary.json").read_text())
    other = json.loads((run_dir / "process-1" / "summary.json").read_text())
    assert lead["processes"] == other["processes"] == 2
    assert lead["final_step"] == other["final_step"] == 120
    assert lead["same_params_on_every_process"] and other["same_params_on_every_process"]
    assert lead["params_sha256"] == other["params_sha256"]
    first_params = lead["params_sha256"]
    saved = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert saved == ["000000000040", "000000000080", "000000000120"]
    evals = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in evals if r["kind"] == "eval"] == [0, 40, 80, 120]
    assert not (run_dir / "process-1" / "checkpoints").exists()  # one set, the run's

    procs = start(run_dir, cache, 160, resume=True)  # a raised budget: one more epoch
    for proc, (_, err) in zip(procs, finish(procs)):
        assert proc.returncode == 0, err[-2000:]
    lead = json.loads((run_dir / "summary.json").read_text())
    other = json.loads((run_dir / "process-1" / "summary.json").read_text())
    assert lead["final_step"] == other["final_step"] == 160
    assert lead["params_sha256"] == other["params_sha256"] != first_params
    assert (run_dir / "checkpoints" / "000000000160").is_dir()


def _evaluated(run_dir) -> bool:
    metrics = run_dir / "metrics.jsonl"
    return metrics.is_file() and '"kind": "eval"' in metrics.read_text()


def test_a_killed_process_ends_the_other_with_one_line(tmp_path, cache):
    """Process 1 is killed once process 0 has made its first evaluation; process 0 then waits on
    it in training's first collective. (Process 0 reads the programs the test above cached;
    process 1 compiles its own, as JAX writes the cache from process 0 only, so killing it this
    early spares most of that compile. The first evaluation runs before the first epoch here:
    beside it, it would be logged only after process 1 had compiled everything.)"""
    run_dir = tmp_path / "run"
    procs = start(run_dir, cache, 4000, extra=("--first_eval_in_background", "false"))
    deadline = time.time() + LIMIT_S
    while not _evaluated(run_dir) and time.time() < deadline:
        if any(p.poll() is not None for p in procs):
            break
        time.sleep(1)
    assert procs[1].poll() is None, "the run ended before it could be killed"
    procs[1].send_signal(signal.SIGKILL)
    killed_at = time.time()
    (_, err), _ = finish(procs)
    assert procs[0].returncode not in (0, None)
    lines = [line for line in err.splitlines() if line.startswith("train.py:")]
    assert "Traceback" not in err, err[-3000:]
    assert "other processes" in lines[-1] or "jax.distributed" in lines[-1], lines[-1]
    assert time.time() - killed_at < 300
