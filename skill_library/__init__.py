"""The skills: one folder each, registered with the runtime by :func:`register_skills`.

The runtime calls :func:`register_skills` through this package's ``hetskills.skills`` entry
point (``pyproject.toml``); adding a skill is its folder plus one line here.
"""

from pathlib import Path

SHIPPED_CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"


def register_skills(register, add_shipped_dir) -> None:
    from .inbetweening.skill import InbetweeningSkill
    from .path_follow.skill import PathFollowSkill
    from .pick_place.skill import CarryToSkill, PickUpSkill, PutDownSkill
    from .scene_interaction.skill import SceneInteractionSkill
    from .strike.skill import StrikeSkill
    from .text_to_motion.skill import TextToMotionSkill
    from .tracking import TrackingSkill
    from .vr_tracking.skill import VRTrackingSkill

    register(TrackingSkill())
    register(TextToMotionSkill())
    register(VRTrackingSkill())
    register(PathFollowSkill())
    register(InbetweeningSkill())
    register(SceneInteractionSkill())
    register(StrikeSkill())
    register(PickUpSkill())
    register(CarryToSkill())
    register(PutDownSkill())
    add_shipped_dir(SHIPPED_CHECKPOINTS)
