"""The motion tracking skill (``F^trc``): follow a reference clip; trained with the shared decoder in stage 1.

Files: ``encoder.py`` (the part-wise future encoders), ``skill.py`` (what the runtime calls: the
unit's clip schedule, ``goal``, ``status``), ``goal.py`` (the goal features), ``task.py`` (the
training task: episodes, reward, termination), ``rewards.py`` and ``fused_reward.py`` (the named
reward terms and their fused CPU kernel), ``policy.py`` (encoder + decoder, loaders), ``eval.py``
(success rate and MPJPE over a library), ``export.py`` (the safetensors checkpoints).
"""

from .encoder import TrackingEncoder, TrackingEncoderConfig, duplicate_first_frame
from .skill import TrackingSkill

__all__ = ["TrackingEncoder", "TrackingEncoderConfig", "TrackingSkill", "duplicate_first_frame"]
