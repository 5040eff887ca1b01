"""The runtime's side of skills: the :class:`Skill` interface, its registry, the checkpoint format."""

from .base import Skill, UnitContext, UnitStatus
from .checkpoints import CheckpointError, MissingCheckpointError, save_module
from .registry import (
    DECODER_NAME,
    ENV_VAR,
    available,
    check_compatible,
    checkpoint_root,
    get,
    load_decoder,
    load_skill,
    register,
    skills,
)

__all__ = [
    "DECODER_NAME",
    "ENV_VAR",
    "CheckpointError",
    "MissingCheckpointError",
    "Skill",
    "UnitContext",
    "UnitStatus",
    "available",
    "check_compatible",
    "checkpoint_root",
    "get",
    "load_decoder",
    "load_skill",
    "register",
    "save_module",
    "skills",
]
