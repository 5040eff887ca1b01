"""`--set key=value` overrides of the training command lines."""

import pytest

from training.stages.scene_interaction import load_hsi_config
from training.train_tracking import parse_overrides


def test_values_are_yaml_and_an_exponent_without_a_dot_is_a_number():
    parsed = parse_overrides(["algorithm.policy_lr=5e-6", "a=2.0e-5", "runner.out=runs/x", "b=[1, 2]", "c=true", "d=abc1e5", "e="])
    assert parsed == {"algorithm.policy_lr": 5e-6, "a": 2e-5, "runner.out": "runs/x", "b": [1, 2], "c": True, "d": "abc1e5", "e": None}
    cfg = load_hsi_config("training/configs/hsi_cpu.yaml", parse_overrides(["algorithm.policy_lr=5e-6"]))
    assert cfg.algorithm.policy_lr == pytest.approx(5e-6)
    with pytest.raises(SystemExit, match="key=value"):
        parse_overrides(["policy_lr"])
