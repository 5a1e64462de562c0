"""What a run shows and keeps as it goes: compile time, progress bar, metrics.jsonl,
TensorBoard and the paper's two plots."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import jax

from mjx_grasp.files import replace_with
from mjx_grasp.training.rundir import read_metrics


class CompileTimer:
    """Sums JAX's compile-stage durations (tracing, lowering, XLA compile) as they happen."""

    EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
              "/jax/core/compile/jaxpr_to_mlir_module_duration",
              "/jax/core/compile/backend_compile_duration")

    def __init__(self):
        self.seconds = 0.0
        self.active = True
        self.programs: dict[str, dict[str, float]] = {}  # XLA compiles by program: count, seconds
        self.stages = {name.rsplit("/", 1)[-1]: 0.0 for name in self.EVENTS}  # seconds by stage
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, name, duration, fun_name=None, **_):
        if self.active and name in self.EVENTS:
            self.seconds += duration
            self.stages[name.rsplit("/", 1)[-1]] += duration
            if name == self.EVENTS[-1] and fun_name:
                entry = self.programs.setdefault(str(fun_name), {"count": 0, "s": 0.0})
                entry["count"] += 1
                entry["s"] += duration

    def biggest(self, min_seconds: float = 0.5) -> dict[str, dict[str, float]]:
        """The programs whose compiling took at least min_seconds, longest first."""
        big = [(k, v) for k, v in self.programs.items() if v["s"] >= min_seconds]
        return dict(sorted(big, key=lambda kv: -kv[1]["s"]))


class TrainingRate:
    """Env steps per second of training, measured from the first log after compiling on (a
    training episodes' log, or the evaluation that ends the first epoch), so that the time spent
    compiling does not count and the evaluations do."""

    def __init__(self):
        self.first: tuple[int, float] | None = None
        self.rate: float | None = None

    def update(self, step: int, now: float) -> float | None:
        if self.first is None:
            self.first = (step, now)
        elif now > self.first[1] and step > self.first[0]:
            self.rate = (step - self.first[0]) / (now - self.first[1])
        return self.rate

    def describe(self, step: int, total: int) -> str:
        """What the progress bar says of speed: compiling, measuring, or the rate and time left."""
        if self.first is None:
            return "compiling"
        if self.rate is None:
            return "measuring speed"
        left = max(total - step, 0) / self.rate
        return f"{self.rate:,.0f} steps/s, {_clock(left)} left"


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def host_memory_mb() -> float | None:
    """This process's resident host memory in MB (Linux's /proc; None where there is none), so
    that a long run's metrics show whether it grows."""
    try:
        resident_pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return round(resident_pages * os.sysconf("SC_PAGE_SIZE") / 2**20, 1)


class RunLogger:
    """Progress bar, metrics.jsonl, TensorBoard and the two plots, fed by Brax's callbacks."""

    def __init__(self, run_dir: Path, total_steps: int, step_offset: int, show_progress: bool):
        from tensorboardX import SummaryWriter
        from tqdm import tqdm

        self.run_dir = run_dir
        self.step_offset = step_offset
        self.jsonl = open(run_dir / "metrics.jsonl", "a+b")  # appends, wherever it has read
        last_byte = b"\n"
        if self.jsonl.tell():
            self.jsonl.seek(-1, os.SEEK_END)
            last_byte = self.jsonl.read(1)
        if last_byte != b"\n":
            # An earlier run was killed mid-write: end its cut line, so that the next record
            # starts a line of its own instead of joining the cut one (and being lost with it)
            self.jsonl.write(b"\n")
        self.tb = SummaryWriter(str(run_dir / "tensorboard"))
        # tqdm's own rate and ETA would count compiling; the postfix carries ours instead
        self.bar = tqdm(total=total_steps, initial=step_offset, unit="step", unit_scale=True,
                        dynamic_ncols=True, disable=not show_progress,
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}] {postfix}")
        self.rate = TrainingRate()
        self.bar.set_postfix_str(self.rate.describe(step_offset, total_steps))
        self.records = read_metrics(run_dir)  # a resumed run's earlier records, for the plots
        self.last_reward = self.last_success = None

    def log(self, kind: str, step: int, metrics: dict[str, Any]) -> dict:
        step = int(step) + self.step_offset
        values = {k: float(v) for k, v in metrics.items() if _is_scalar(v)}
        memory = host_memory_mb()
        if memory is not None:
            values["host/memory_mb"] = memory
        record = {"kind": kind, "step": step, "time": time.time(), **values}
        self.records.append(record)
        self._append(json.dumps(record) + "\n")
        for k, v in values.items():
            self.tb.add_scalar(k, v, step)
        self.tb.flush()
        if kind == "train" or step > self.step_offset:  # the leg's first evaluation precedes it
            self.rate.update(step, record["time"])
        if kind == "train":
            self.last_reward = values.get("episode/sum_reward", self.last_reward)
        else:
            self.last_reward = values.get("eval/episode_reward", self.last_reward)
            self.last_success = values.get("eval/episode_success_delta", self.last_success)
            self.plot()
        self.bar.n = min(max(self.bar.n, step), self.bar.total)
        parts = [self.rate.describe(step, self.bar.total)]
        if self.last_reward is not None:
            parts.append(f"reward {self.last_reward:.1f}")
        if self.last_success is not None:
            parts.append(f"success {self.last_success:.0%}")
        self.bar.set_postfix_str(", ".join(parts), refresh=False)
        self.bar.refresh()
        return record

    def _append(self, line: str) -> None:
        """One metrics.jsonl line, whole or not at all: a write cut short (a full disk) is
        taken back before the error goes on."""
        end = self.jsonl.seek(0, os.SEEK_END)
        try:
            self.jsonl.write(line.encode())
            self.jsonl.flush()
        except OSError:
            self.jsonl.truncate(end)
            raise

    def plot(self) -> None:
        """Figures 4 and 5 of the paper: mean episode reward and success rate against env steps."""
        plot_metrics(self.records, self.run_dir)

    def close(self):
        self.bar.close()
        self.jsonl.close()
        self.tb.close()


def plot_metrics(records: list[dict], out_dir: Path) -> bool:
    """Write reward.png and success.png from metrics records; False if matplotlib is missing."""
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = [r for r in records if r["kind"] == "eval"]
    trains = [r for r in records if r["kind"] == "train" and "episode/sum_reward" in r]
    for name, key, train_key, label in (
        ("reward.png", "eval/episode_reward", "episode/sum_reward", "mean episode reward"),
        ("success.png", "eval/episode_success_delta", "episode/success_delta", "success rate"),
    ):
        fig, ax = plt.subplots(figsize=(6, 4))
        if trains and any(train_key in r for r in trains):
            ax.plot([r["step"] for r in trains if train_key in r],
                    [r[train_key] for r in trains if train_key in r],
                    color="0.6", lw=1, label="training episodes")
        if evals:
            ax.plot([r["step"] for r in evals], [r.get(key, math.nan) for r in evals],
                    "o-", color="C0", label="evaluation (deterministic)")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label)
        if name == "success.png":
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
        fig.tight_layout()
        replace_with(Path(out_dir) / name, lambda tmp, fig=fig: fig.savefig(tmp, dpi=100))
        plt.close(fig)
    return True


def _is_scalar(v) -> bool:
    try:
        return getattr(v, "ndim", 0) == 0 and math.isfinite(float(v))
    except (TypeError, ValueError):
        return False

