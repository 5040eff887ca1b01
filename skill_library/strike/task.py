"""The strike training task (paper appendix "Downstream Task Rewards and Settings", Strike).

The world holds one :class:`~hetskills_runtime.sim.scene.StrikeTarget` (a free-jointed upright cylinder,
``target_height`` x ``target_radius``, ``target_mass``), the task's :meth:`StrikeTask.scene`. An episode
starts from the standing pose at the origin with a random heading; the target is put upright, at rest,
``min_distance`` to ``max_distance`` (0.5-10 m, the paper's) away horizontally in a random direction with
a random yaw: the episode's ``HumanoidState.object_pos`` / ``object_rot``.

Observation groups: ``proprioception`` (``s_t``), ``memory`` (``H_t``, the prior's history frames, as in
path follow), ``task`` (:func:`target_observation`: the target's base relative to the root and its up
axis, both in the root's heading frame: 6 values); the env adds ``history`` (``a_{t-1}``).

Reward (the paper's): ``r = 0.6 r_rot + 0.2 r_vel + 0.1 r_prog + 0.1 r_toward - clip(lambda P, 0, 0.1)``,
:func:`strike_terms` (terms ``rot``, ``vel``, ``prog``, ``toward``, weighted, and ``energy``):

* ``r_rot = max(1 - u^T R_target u, 0)`` (u = world up: 1 - cos of the tilt);
* ``r_vel = exp(-4 (2.5 - v_along)^2)``, ``v_along`` the root's horizontal velocity toward the target;
* ``r_prog = clamp((D_0 - D_t) / (D_0 + eps), 0, 1)``, the horizontal root-target distance at the start and now;
* ``r_toward = clamp(d_face . d_target, 0, 1)``, the heading and the horizontal direction to the target;
* ``P = sum |tau_i qdot_i|`` over all 69 hinges, ``lambda = 1e-5``.

Once the target's tilt has exceeded ``knocked_angle`` (78 degrees, the ``knocked_down`` predicate's
default) the strike part is 1 (each term at its maximum weight) for the rest of the episode; the energy
term still applies. Termination: a fall (the pelvis below ``fall_height``, 0.3 m), or a foul. Truncation:
``down_seconds`` after the target was knocked down; the env's ``max_episode_seconds`` is the time limit.

Which bodies may strike (``striking_parts``, parts of ``SimReadout.object_touch``: the style's, :data:`STRIKING_PARTS`,
the legs for a kick and the hands for a push): the first touch of the target must be by one of them. A first touch
by any other part of the humanoid (the chest walking into it, a hip) is a foul: the episode terminates there, so a
knock-down always follows a strike with the right bodies. Contacts are counted per control step (the most contacts
of any of its 4 substeps, per part). Empty ``striking_parts``: any body counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.env.task import EpisodeStart, NoEpisodeMemory, TaskStep
from hetskills_runtime.sim.backend import HumanoidState
from hetskills_runtime.sim.model import TOUCH_GROUPS
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception, select_bodies
from hetskills_runtime.sim.scene import Scene, StrikeTarget
from skill_library.text_to_motion.history import StateHistory
from skill_library.text_to_motion.task import neutral_state, standing_proprioception

__all__ = ["StrikeTask", "StrikeTaskConfig", "TASK_DIM", "TARGET_NAME", "target_observation", "target_up", "reward_rot",
           "reward_vel", "reward_prog", "reward_toward", "energy_penalty", "strike_terms", "make_strike_env", "STRIKING_PARTS",
           "first_touch_fouls", "touch_columns"]

TASK_DIM = 6  # the target's base (3) and up axis (3), heading frame
TARGET_NAME = "strike_target"
WEIGHTS = {"rot": 0.6, "vel": 0.2, "prog": 0.1, "toward": 0.1}
_UP = (0.0, 0.0, 1.0)
STRIKING_PARTS: dict[str, tuple[str, ...]] = {"kick": ("left_leg", "right_leg"), "push": ("left_hand", "right_hand")}
_PARTS = [name for name, _ in TOUCH_GROUPS]


@dataclass
class StrikeTaskConfig:
    min_distance: float = 0.5  # m, horizontal, root to the target's axis (the paper's)
    max_distance: float = 10.0
    target_height: float = 1.6  # m (StrikeTarget's defaults)
    target_radius: float = 0.15
    target_mass: float = 10.0  # kg
    approach_speed: float = 2.5  # m/s, r_vel's v_along target
    knocked_angle: float = 78.0  # degrees of tilt: knocked down
    down_seconds: float = 2.0  # truncation after the knock-down
    fall_height: float = 0.3  # m, pelvis
    energy_weight: float = 1e-5  # lambda
    energy_clip: float = 0.1
    history_window: int = 60  # the prior's H_t
    history_frames: int = 6
    striking_parts: list[str] = field(default_factory=list)  # TOUCH_GROUPS names allowed to strike; empty: any body

    def __post_init__(self) -> None:
        unknown = [p for p in self.striking_parts if p not in _PARTS[1:]]
        if unknown:
            raise ValueError(f"striking_parts: unknown part(s) {unknown}; expected some of {_PARTS[1:]}")


# -- geometry and the reward terms (each a plain function of tensors) --------------------------------
def target_up(rot: Tensor) -> Tensor:
    """(n, 3) the target's axis (its local +Z) in the world, for wxyz ``rot`` (n, 4)."""
    return R.quat_rotate(R.quat_normalize(rot), torch.tensor(_UP, dtype=rot.dtype).expand(rot.shape[:-1] + (3,)))


def _to_heading(root_rot: Tensor, v: Tensor) -> Tensor:
    yaw = R.heading_angle(root_rot)
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], -1)


def target_observation(root_pos: Tensor, root_rot: Tensor, target_pos: Tensor, target_rot: Tensor) -> Tensor:
    """(n, 6): the target's base relative to the root and its up axis, in the root's heading frame."""
    return torch.cat([_to_heading(root_rot, target_pos - root_pos), _to_heading(root_rot, target_up(target_rot))], -1)


def horizontal_distance(root_pos: Tensor, target_pos: Tensor) -> Tensor:
    return (target_pos[..., :2] - root_pos[..., :2]).norm(dim=-1)


def reward_rot(target_rot: Tensor) -> Tensor:
    """``max(1 - u^T R_target u, 0)``."""
    return (1.0 - target_up(target_rot)[..., 2]).clamp(min=0.0)


def _direction(root_pos: Tensor, target_pos: Tensor) -> Tensor:
    d = target_pos[..., :2] - root_pos[..., :2]
    return d / d.norm(dim=-1, keepdim=True).clamp_min(1e-6)


def reward_vel(root_pos: Tensor, root_vel: Tensor, target_pos: Tensor, speed: float = 2.5) -> Tensor:
    """``exp(-4 (speed - v_along)^2)``, ``v_along`` the horizontal root velocity along the direction to the target."""
    along = (root_vel[..., :2] * _direction(root_pos, target_pos)).sum(-1)
    return torch.exp(-4.0 * (speed - along) ** 2)


def reward_prog(start_distance: Tensor, distance: Tensor, eps: float = 1e-6) -> Tensor:
    """``clamp((D_0 - D_t) / (D_0 + eps), 0, 1)``."""
    return ((start_distance - distance) / (start_distance + eps)).clamp(0.0, 1.0)


def reward_toward(root_pos: Tensor, root_rot: Tensor, target_pos: Tensor) -> Tensor:
    """``clamp(d_face . d_target, 0, 1)``, the character's heading and the horizontal direction to the target."""
    yaw = R.heading_angle(root_rot)
    face = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
    return (face * _direction(root_pos, target_pos)).sum(-1).clamp(0.0, 1.0)


def energy_penalty(actuator_force: Tensor, hinge_vel: Tensor, weight: float = 1e-5, clip: float = 0.1) -> Tensor:
    """``-clip(lambda sum_i |tau_i qdot_i|, 0, clip)`` over all the hinges given."""
    return -(weight * (actuator_force * hinge_vel).abs().sum(-1)).clamp(0.0, clip)


def strike_terms(root_pos: Tensor, root_rot: Tensor, root_vel: Tensor, target_pos: Tensor, target_rot: Tensor,
                 start_distance: Tensor, knocked: Tensor, actuator_force: Tensor, hinge_vel: Tensor,
                 cfg: StrikeTaskConfig | None = None) -> dict[str, Tensor]:
    """The weighted reward terms by name (their sum is the reward); ``knocked`` (n,) bool rows get the strike part 1."""
    cfg = cfg or StrikeTaskConfig()
    raw = {"rot": reward_rot(target_rot), "vel": reward_vel(root_pos, root_vel, target_pos, cfg.approach_speed),
           "prog": reward_prog(start_distance, horizontal_distance(root_pos, target_pos)),
           "toward": reward_toward(root_pos, root_rot, target_pos)}
    terms = {k: WEIGHTS[k] * torch.where(knocked, torch.ones_like(v), v) for k, v in raw.items()}
    terms["energy"] = energy_penalty(actuator_force, hinge_vel, cfg.energy_weight, cfg.energy_clip)
    return terms


def touch_columns(parts) -> list[int]:
    """The columns of ``SimReadout.object_touch`` (model.TOUCH_GROUPS) of the named parts."""
    return [_PARTS.index(p) for p in parts]


def first_touch_fouls(touch: Tensor, striking: list[int], struck: Tensor) -> tuple[Tensor, Tensor]:
    """(fouled, struck) after a step: ``touch`` (n, G) contacts per part (column 0 the whole humanoid), ``striking`` the
    columns of the parts allowed to strike, ``struck`` (n,) whether one of them has touched the target already. A step
    whose contacts include other parts than the striking ones, before any strike, fouls."""
    by_striker = touch[:, striking].sum(-1)
    fouled = ~struck & (touch[:, 0] > by_striker)
    return fouled, struck | (by_striker > 0)


# -- the task --------------------------------------------------------------------------------------
class StrikeTask(NoEpisodeMemory):
    def __init__(self, config: StrikeTaskConfig | None = None):
        self.cfg = config or StrikeTaskConfig()

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "memory": self.cfg.history_frames * PROPRIO_DIM, "task": TASK_DIM}

    def scene(self) -> Scene:
        c = self.cfg
        return Scene(objects=[StrikeTarget(name=TARGET_NAME, position=(2.0, 0.0, 0.0), height=c.target_height, radius=c.target_radius,
                                           mass=c.target_mass)])

    def bind(self, env) -> None:
        self.env, n = env, env.num_envs
        self.index = list(env.model.objects).index(TARGET_NAME)  # the target's column of object_pos / object_rot
        self.num_objects = len(env.model.objects)
        self.history = StateHistory(n, PROPRIO_DIM, self.cfg.history_window, self.cfg.history_frames)
        self.last_proprio = torch.zeros(n, PROPRIO_DIM)
        self.start_distance = torch.ones(n)
        self.knocked = torch.zeros(n, dtype=torch.bool)
        self.knocked_at = torch.zeros(n)  # env.elapsed when knocked down
        self.struck = torch.zeros(n, dtype=torch.bool)  # a striking part has touched the target
        self.striking = touch_columns(self.cfg.striking_parts)

    def draw_targets(self, root_xy: Tensor) -> tuple[Tensor, Tensor]:
        """Random upright target poses ((n, 3), (n, 4) wxyz) ``min_distance``-``max_distance`` from ``root_xy`` (n, 2)."""
        cfg, g, n = self.cfg, self.env.generator, len(root_xy)
        distance = cfg.min_distance + torch.rand(n, generator=g) * (cfg.max_distance - cfg.min_distance)
        angle = (torch.rand(n, generator=g) * 2 - 1) * math.pi
        pos = torch.zeros(n, 3)
        pos[:, :2] = root_xy + distance[:, None] * torch.stack([torch.cos(angle), torch.sin(angle)], -1)
        yaw = (torch.rand(n, generator=g) * 2 - 1) * math.pi
        return pos, R.quat_from_axis_and_angle(torch.tensor(_UP).expand(n, 3), yaw)

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        env, options, n = self.env, options or {}, len(ids)
        g = env.generator
        heading = torch.as_tensor(options["heading"]).float() if "heading" in options else (torch.rand(n, generator=g) * 2 - 1) * math.pi
        base = neutral_state(n, env.model.standing_height)
        root_rot = R.quat_from_axis_and_angle(torch.tensor(_UP).expand(n, 3), heading)
        if "target_pos" in options:
            target_pos = torch.as_tensor(options["target_pos"]).float()
            target_rot = (torch.as_tensor(options["target_rot"]).float() if "target_rot" in options
                          else torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(n, 4))
        else:
            target_pos, target_rot = self.draw_targets(base.root_pos[:, :2])
        if env.readout is not None:  # other free objects (a scene given to the env) stay where they are
            object_pos, object_rot = env.readout.object_pos[ids].clone(), env.readout.object_rot[ids].clone()
        else:
            object_pos = torch.zeros(n, self.num_objects, 3)
            object_rot = torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(n, self.num_objects, 1)
        object_pos[:, self.index], object_rot[:, self.index] = target_pos, target_rot
        state = HumanoidState(base.root_pos, root_rot, base.root_vel, base.root_angvel, base.hinge_pos, base.hinge_vel,
                              object_pos=object_pos, object_rot=object_rot)
        self.start_distance[ids] = horizontal_distance(base.root_pos, target_pos)
        self.knocked[ids] = False
        self.knocked_at[ids] = 0.0
        self.struck[ids] = False
        now = standing_proprioception(n, env.model.standing_height)  # heading-frame features: the same for every heading
        self.history.fill_constant(ids, now)
        self.last_proprio[ids] = now
        return EpisodeStart(state, state.hinge_pos.clone(), torch.zeros(n, dtype=torch.float64), {})

    def target_pose(self, readout, rows: Tensor | None = None) -> tuple[Tensor, Tensor]:
        pos, rot = readout.object_pos[:, self.index], readout.object_rot[:, self.index]
        return (pos, rot) if rows is None else (pos[rows], rot[rows])

    def observe(self, readout, rows: Tensor | None = None) -> dict[str, Tensor]:
        r = readout
        pos, rot, vel, angvel = select_bodies(r, rows)
        memory = self.history.sample() if rows is None else self.history.sample()[rows]
        target_pos, target_rot = self.target_pose(r, rows)
        task = target_observation(pos[:, 0], rot[:, 0], target_pos, target_rot)
        return {"proprioception": proprioception(pos, rot, vel, angvel), "memory": memory, "task": task}

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        cfg, env = self.cfg, self.env
        self.history.push(self.last_proprio)
        self.last_proprio = proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
        target_pos, target_rot = self.target_pose(r)
        tilt = StrikeTarget.tilt_angle(target_rot)
        if self.striking and r.object_touch is not None:
            fouled, self.struck = first_touch_fouls(r.object_touch[:, self.index], self.striking, self.struck)
        else:
            fouled = torch.zeros_like(self.knocked)
        newly = ~self.knocked & ~fouled & (tilt > math.radians(cfg.knocked_angle))
        self.knocked_at = torch.where(newly, env.elapsed, self.knocked_at)
        self.knocked = self.knocked | newly
        root = r.body_pos[:, 0]
        terms = strike_terms(root, r.body_rot[:, 0], r.body_vel[:, 0], target_pos, target_rot, self.start_distance, self.knocked,
                             r.actuator_force, r.hinge_vel, cfg)
        reward = sum(terms.values())
        fallen = root[:, 2] < cfg.fall_height
        truncated = self.knocked & (env.elapsed - self.knocked_at >= cfg.down_seconds - 1e-6)
        return TaskStep(reward, terms, fallen | fouled, truncated,
                        {"target_distance": horizontal_distance(root, target_pos), "target_tilt": tilt, "knocked_down": self.knocked.clone(),
                         "fallen": fallen, "fouled": fouled})


def make_strike_env(env_config=None, task: StrikeTaskConfig | None = None, seed: int = 0):
    from hetskills_runtime.env.batched import BatchedEnv

    return BatchedEnv(StrikeTask(task), env_config, seed=seed)
