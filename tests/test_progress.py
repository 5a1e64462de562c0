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
