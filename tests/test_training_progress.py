"""The training display (training/progress.py) and stopping a run cleanly on a signal."""

import io
import os
import signal

import pytest
from rich.console import Console
from trainer_fixtures import TINY, still_library

from training.progress import TrainingDisplay, stats_line
from training.stages.tracking import TrackingStage, load_train_config

STATS = {"iteration": 12, "samples": 98304, "samples_per_s": 1234.5, "mean_reward": 0.8125, "episode_length": 61.5,
         "failure_rate": 0.25, "value_loss": 10.5, "approx_kl": 0.0213, "clip_fraction": 0.27, "policy_lr": 2e-5}


def _console(terminal: bool) -> tuple[Console, io.StringIO]:
    out = io.StringIO()
    return Console(file=out, force_terminal=terminal, width=100, color_system=None), out


def test_a_log_file_gets_one_greppable_line_per_iteration():
    console, out = _console(terminal=False)
    with TrainingDisplay(100, start=10, console=console) as display:
        display.update({"warmstart_epoch": 3, "bc_mse": 0.0123})
        display.update(STATS)
    lines = out.getvalue().splitlines()
    assert lines[0] == "warm start epoch 3: bc_mse=0.0123"
    assert lines[1] == stats_line(STATS)
    assert lines[1].startswith("iteration=12  samples=98304  samples_per_s=1234  mean_reward=0.8125")


def test_a_terminal_gets_a_live_panel_with_progress_and_the_latest_numbers():
    console, out = _console(terminal=True)
    with TrainingDisplay(100, start=10, console=console, title="stage 1 PPO") as display:
        assert display.live
        display.update(STATS)
        panel = display.table()
    text = out.getvalue()
    assert "stage 1 PPO" in text and "12/100" in text
    assert panel.row_count == 9
    for label, value in (("samples/s", "1,234"), ("failure rate", "0.250"), ("approx KL", "0.0213"), ("policy rate", "2.00e-05")):
        assert label in text and value in text
    assert "iteration=12" not in text  # no log lines under the panel


@pytest.fixture(scope="module")
def library():
    return still_library()


def test_a_signal_ends_training_after_the_iteration_with_a_checkpoint(library, tmp_path):
    out = tmp_path / "run"
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out), "warmstart.env_steps": 0}), library)
    before = signal.getsignal(signal.SIGTERM)

    def log(stats):
        if stats["iteration"] == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # what `kill` or a scheduler's preemption sends

    stats = trainer.train(50, log=log)
    assert stats["stopped"] and trainer.runner.iteration == 2
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is only installed while training
    resumed = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out)}), library)
    assert resumed.runner.resume() and resumed.runner.iteration == 2
    assert "stopped" not in resumed.train(3) and resumed.runner.iteration == 3


def test_a_second_signal_stops_at_once(library, tmp_path):
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "run"), "warmstart.env_steps": 0}), library)

    def log(stats):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        trainer.train(50, log=log)
    assert trainer.runner.iteration == 1
