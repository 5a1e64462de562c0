"""The progress bar's speed: measured after compiling, one rate, and 'compiling' until then."""

from mjx_grasp.training.progress import TrainingRate


def test_the_rate_leaves_compiling_out_and_the_bar_says_compiling_until_training_logs():
    rate = TrainingRate()
    assert rate.describe(0, 1000) == "compiling"
    rate.update(100, 50.0)  # the first training log, after 50 s of compiling and 100 steps
    assert rate.describe(100, 1000) == "measuring speed"
    rate.update(300, 60.0)  # 200 steps in the 10 s since
    assert rate.rate == 20.0
    assert rate.describe(300, 1000) == "20 steps/s, 0:35 left"


def test_time_left_reads_in_hours_once_it_is_long():
    rate = TrainingRate()
    rate.update(0, 0.0)
    rate.update(10, 10.0)  # 1 step/s
    assert rate.describe(10, 3_610 + 10) == "1 steps/s, 1:00:10 left"


def test_without_training_logs_the_rate_comes_from_evaluations_after_the_first_epoch(
        tmp_path, monkeypatch):
    from types import SimpleNamespace

    from mjx_grasp.training import progress

    clock = iter([10.0, 100.0, 110.0])  # before the first epoch; after it (compiled); one more
    monkeypatch.setattr(progress, "time", SimpleNamespace(time=lambda: next(clock)))
    logger = progress.RunLogger(tmp_path, total_steps=1000, step_offset=0, show_progress=False)
    logger.log("eval", 0, {"eval/episode_reward": 1.0})
    assert logger.rate.describe(0, 1000) == "compiling"
    logger.log("eval", 100, {"eval/episode_reward": 2.0})
    assert logger.rate.describe(100, 1000) == "measuring speed"
    logger.log("eval", 300, {"eval/episode_reward": 3.0})
    logger.close()
    assert logger.rate.describe(300, 1000) == "20 steps/s, 0:35 left"
