"""The strike skill as the runtime sees it: approach a strike target and knock it over, kicking or pushing.

``begin`` finds the unit's target (a ``strike_target`` of the program scene, its column among the scene's
free objects), records the horizontal distance to it and starts the prior's history (the current state
repeated, as the text-to-motion skill). It refuses (``ValueError``) a unit whose ``style`` (``kick`` or
``push``) differs from the checkpoint's: one ``strike`` checkpoint is trained with one prompt set, and its
style is stored in the encoder's config (``StrikeEncoderConfig.style``) and in the manifest (``style``);
train and export the other style (``training/configs/strike_<style>_cpu.yaml``) to run it.
``goal`` gives the proprioception, the history frames and the task observation (the target's base and up
axis in the heading frame, as in training). ``status``: the schedule is complete once the target's tilt
exceeds the ``knocked_down`` predicate's default angle (78 degrees); the character is lost on a fall (the
pelvis below 0.3 m) or on a foul, as in training: the target first touched by another part than the style's
striking parts (the legs for a kick, the hands for a push; ``SimReadout.object_touch``, when the state has it).

The target's pose is read from ``state.object_pos`` / ``state.object_rot`` ((n, K, 3) / (n, K, 4), the
scene's free objects in order) when the state carries them; a state of the character alone (the
executor's rows today) falls back to the target's pose in the program scene (where it stands until hit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.program.models import KnockedDown, StrikeUnit
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.sim.scene import StrikeTarget
from hetskills_runtime.skills import Skill, UnitStatus
from skill_library.text_to_motion.history import StateHistory

from .encoder import STRIKE_STYLES, StrikeEncoder, StrikeEncoderConfig
from .task import STRIKING_PARTS, TASK_DIM, StrikeTaskConfig, first_touch_fouls, horizontal_distance, reward_prog, target_observation, touch_columns

KNOCKED_ANGLE = float(KnockedDown.model_fields["angle"].default)  # degrees


@dataclass
class StrikeSchedule:
    target: str  # the scene object's name
    index: int  # its column among the scene's free objects
    scene_pos: Tensor  # (n, 3) its pose in the program scene (the fallback of a state without objects)
    scene_rot: Tensor  # (n, 4)
    start_distance: Tensor  # (n,) horizontal, root to target, at the unit's start
    history: StateHistory
    last: Tensor  # (n, 289)
    style: str
    struck: Tensor | None = None  # (n,) bool: a striking part has touched the target
    fouled: Tensor | None = None  # (n,) bool: another part touched it first


class StrikeSkill(Skill):
    name = "strike"
    unit_model = StrikeUnit
    encoder_config = StrikeEncoderConfig
    condition = StrikeEncoder.condition

    def evaluation(self):
        from skill_library import downstream_eval

        return downstream_eval

    def __init__(self, task: StrikeTaskConfig | None = None):
        self.task = task or StrikeTaskConfig()

    def encoder_class(self):
        return StrikeEncoder

    def unit_problems(self, unit: StrikeUnit, encoder) -> list[tuple[tuple, str]]:
        style, problems = unit.condition.style, []
        trained = getattr(encoder.config, "style", "") or "unknown"
        if trained != style:
            problems.append((("condition", "style"), f"the unit asks for a {style!r} strike but the strike checkpoint was trained "
                             f"for {trained!r}; train and export one with training/configs/strike_{style}_cpu.yaml, or ask for "
                             f"style: {trained}"))
        if encoder.config.task_dim != TASK_DIM:
            problems.append((("condition",), f"the strike encoder reads {encoder.config.task_dim} task values, the skill gives {TASK_DIM}"))
        return problems

    def begin(self, unit: StrikeUnit, context) -> StrikeSchedule:
        cond, state, scene = unit.condition, context.state, context.scene
        if cond.style not in STRIKE_STYLES:
            raise ValueError(f"strike: style {cond.style!r} is not one of {', '.join(STRIKE_STYLES)}")
        encoder = context.encoder
        if encoder is not None:
            problems = self.unit_problems(unit, encoder)
            if problems:
                raise ValueError(f"strike: {problems[0][1]}")
        if scene is None:
            raise ValueError(f"strike needs the program scene's strike target {cond.target!r}")
        obj = scene.object(cond.target)
        if not isinstance(obj, StrikeTarget):
            raise ValueError(f"strike: {cond.target!r} is a {obj.kind}, not a strike_target")
        n = state.body_pos.shape[0]
        pos = torch.tensor(obj.position, dtype=torch.float32).expand(n, 3).clone()
        rot = torch.tensor(obj.quat, dtype=torch.float32).expand(n, 4).clone()
        schedule = StrikeSchedule(cond.target, scene.free_objects.index(cond.target), pos, rot, torch.zeros(n), None, None, cond.style)
        target_pos, _ = self._target(state, schedule)
        schedule.start_distance = horizontal_distance(state.body_pos[:, 0].float(), target_pos)
        cfg = encoder.config.prior if encoder is not None else StrikeEncoderConfig().prior
        schedule.history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        schedule.last = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        schedule.history.fill_constant(torch.arange(n), schedule.last)
        schedule.struck, schedule.fouled = torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)
        return schedule

    @staticmethod
    def _target(state, c: StrikeSchedule) -> tuple[Tensor, Tensor]:
        """(n, 3), (n, 4): the target's pose now (the state's objects, else where the scene put it)."""
        pos, rot = getattr(state, "object_pos", None), getattr(state, "object_rot", None)
        if pos is None or rot is None:
            return c.scene_pos, c.scene_rot
        return pos[:, c.index].float(), rot[:, c.index].float()

    def goal(self, state, condition: StrikeSchedule, t: float) -> dict[str, Tensor]:
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        if t > 0:  # the state of the step before joins the history (as in training)
            condition.history.push(condition.last)
        condition.last = now
        target_pos, target_rot = self._target(state, condition)
        task = target_observation(state.body_pos[:, 0], state.body_rot[:, 0], target_pos, target_rot)
        return {"proprioception": now, "memory": condition.history.sample(), "task": task}

    def status(self, state, condition: StrikeSchedule, t: float) -> UnitStatus:
        target_pos, target_rot = self._target(state, condition)
        down = StrikeTarget.tilt_angle(target_rot) > math.radians(KNOCKED_ANGLE)
        fallen = state.body_pos[:, 0, 2] < self.task.fall_height
        touch = getattr(state, "object_touch", None)
        if touch is not None:
            fouled, condition.struck = first_touch_fouls(touch[:, condition.index], touch_columns(STRIKING_PARTS[condition.style]),
                                                         condition.struck)
            condition.fouled |= fouled
        approach = reward_prog(condition.start_distance, horizontal_distance(state.body_pos[:, 0], target_pos))
        progress = float(torch.where(down, torch.ones_like(approach), 0.5 * approach).min())
        # A fall is the executor's own "fall" (the same pelvis height); what else is lost here is a foul.
        return UnitStatus(schedule_complete=down & ~condition.fouled, lost=fallen | condition.fouled, lost_reason="foul", progress=progress)
