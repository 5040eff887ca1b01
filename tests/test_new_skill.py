"""A new skill touches its own module and the registry, nothing else: a toy "balance" skill, defined
here, is registered, appears in the program schema, loads from its checkpoint, compiles and runs
through the executor's one loop (and the batched env is unaware of it too)."""

import re
from dataclasses import asdict, dataclass, field
from typing import Literal

import pytest
import torch
from program_fixtures import export_untrained_tracking
from pydantic import Field
from torch import nn

from hetskills_runtime.character.skeleton import part_dof_indices
from hetskills_runtime.decoder import mlp
from hetskills_runtime.program.common import _Model
from hetskills_runtime.program.compile import compile_program
from hetskills_runtime.program.executor import ProgramExecutor
from hetskills_runtime.program.loader import load_program, schema_text
from hetskills_runtime.program.models import TaskUnit, Terminate
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.skills import Skill, UnitStatus, load_decoder, register, save_module
from hetskills_runtime.skills.registry import unregister


class BalanceCondition(_Model):
    lean: float = Field(0.0, ge=-0.3, le=0.3, description="Forward lean to hold, rad.")


class BalanceUnit(TaskUnit):
    skill: Literal["balance"] = "balance"
    condition: BalanceCondition = Field(default_factory=BalanceCondition, description="How to stand.")
    terminate: Terminate = Field(description="When the unit ends.")


@dataclass
class BalanceEncoderConfig:
    num_parts: int = 2
    latent_dim: int = 64
    hidden: list[int] = field(default_factory=lambda: [16])

    def to_dict(self) -> dict:
        return asdict(self)


class BalanceEncoder(nn.Module):
    """Reads the groups proprioception and goal (the lean), nothing of the tracking goal."""

    def __init__(self, config: BalanceEncoderConfig):
        super().__init__()
        self.config = config
        self.parts = nn.ModuleDict({p: mlp([PROPRIO_DIM + 1, *config.hidden, config.latent_dim]) for p in part_dof_indices(config.num_parts)})

    def forward(self, obs):
        x = torch.cat([obs["proprioception"], obs["goal"]], dim=-1)
        return {p: net(x) for p, net in self.parts.items()}


class BalanceSkill(Skill):
    name = "balance"
    unit_model = BalanceUnit
    encoder_config = BalanceEncoderConfig
    condition = "balance"

    def encoder_class(self):
        return BalanceEncoder

    def unit_problems(self, unit, encoder):
        if unit.condition.lean < -0.2:  # stands for a checkpoint that cannot do what a unit asks (a strike style, ...)
            return [(("condition", "lean"), "this checkpoint was not trained to lean back beyond 0.2 rad")]
        return []

    def begin(self, unit, context):
        if unit.condition.lean > 0.2:  # stands for a condition only the run's state can rule out
            raise ValueError("a lean beyond 0.2 rad needs a wall to lean on")
        return torch.full((context.state.body_pos.shape[0], 1), unit.condition.lean)

    def goal(self, state, condition, t):
        return {"proprioception": proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel), "goal": condition}

    def status(self, state, condition, t):
        n = state.body_pos.shape[0]
        return UnitStatus(schedule_complete=torch.zeros(n, dtype=torch.bool), lost=torch.zeros(n, dtype=torch.bool))


PROGRAM = """\
name: stand_and_lean
units:
  - skill: balance
    condition: {lean: 0.1}
    terminate: {kind: duration, seconds: 0.2}
"""


@pytest.fixture
def balance_registered(tmp_path):
    register(BalanceSkill())
    skills = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(skills)
    save_module(skills / "balance", BalanceEncoder(BalanceEncoderConfig()),
                {"name": "balance", "kind": "skill", "condition": "balance", "config": BalanceEncoderConfig().to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    yield skills
    unregister("balance")


def test_a_registered_skill_is_in_the_schema_compiles_and_runs(balance_registered, tmp_path):
    assert '"balance"' in schema_text()  # `hetskills schema` writes it from the registry
    (tmp_path / "p.yaml").write_text(PROGRAM)
    program = load_program(tmp_path / "p.yaml")
    assert isinstance(program.units[0], BalanceUnit) and program.units[0].condition.lean == 0.1
    plan = compile_program(program, skills_root=balance_registered)
    assert isinstance(plan.encoders["balance"], BalanceEncoder)
    outcomes = ProgramExecutor(plan, episodes=2, end_on_fall=False).run()
    assert [(o.skill, o.ended_by, o.success) for o in outcomes] == [("balance", "duration", True)] * 2
    assert outcomes[0].seconds == pytest.approx(0.2, abs=1e-6)


def test_a_bad_condition_of_the_new_skill_is_located(balance_registered, tmp_path):
    (tmp_path / "p.yaml").write_text(PROGRAM.replace("lean: 0.1", "lean: 0.9"))
    with pytest.raises(ValueError, match=r"p\.yaml:4:\d+ .*units\[0\]\.condition\.lean"):
        load_program(tmp_path / "p.yaml")


def test_what_the_checkpoint_cannot_do_is_a_located_compile_problem(balance_registered, tmp_path):
    from hetskills_runtime.program.compile import CompileError, runnable_problems

    (tmp_path / "p.yaml").write_text(PROGRAM.replace("lean: 0.1", "lean: -0.25"))
    program = load_program(tmp_path / "p.yaml")
    problems, _ = runnable_problems(program, skills_root=balance_registered)
    assert len(problems) == 1 and re.match(r".*p\.yaml:4:\d+ units\[0\]\.condition\.lean: this checkpoint was not trained", problems[0])
    with pytest.raises(CompileError, match="lean back"):
        compile_program(program, skills_root=balance_registered)


def test_a_unit_that_cannot_begin_stops_the_program_and_keeps_what_ran(balance_registered, tmp_path):
    two = PROGRAM + """  - skill: balance
    name: lean_far
    condition: {lean: 0.25}
    terminate: {kind: duration, seconds: 0.2}
  - skill: balance
    terminate: {kind: duration, seconds: 0.2}
"""
    (tmp_path / "p.yaml").write_text(two)
    executor = ProgramExecutor(compile_program(load_program(tmp_path / "p.yaml"), skills_root=balance_registered), episodes=2,
                               end_on_fall=False)
    outcomes = executor.run()
    assert [(o.index, o.success) for o in outcomes] == [(0, True), (0, True), (1, False), (1, False), (2, False), (2, False)]
    assert outcomes[2].ended_by == "could not start: units[1] (lean_far): a lean beyond 0.2 rad needs a wall to lean on"
    assert outcomes[4].ended_by == "not run (stopped earlier)"
    assert executor.start_error == "units[1] (lean_far): a lean beyond 0.2 rad needs a wall to lean on"


def test_unregistered_it_is_an_unknown_skill(tmp_path):
    assert '"balance"' not in schema_text()
    (tmp_path / "p.yaml").write_text(PROGRAM)
    with pytest.raises(ValueError, match="balance"):
        load_program(tmp_path / "p.yaml")


class StandTask:
    """A toy training task for the batched env: start standing, reward the pelvis height, end below 0.6 m."""

    def observation_sizes(self):
        return {"proprioception": PROPRIO_DIM, "goal": 1}

    def scene(self):
        return None

    def bind(self, env):
        self.env = env
        self.ends = 0

    def start(self, ids, options):
        from hetskills_runtime.env.task import EpisodeStart
        from hetskills_runtime.sim.backend import HumanoidState

        n = len(ids)
        rot = torch.zeros(n, 4)
        rot[:, 0] = 1
        pos = torch.tensor([[0.0, 0.0, self.env.model.standing_height]]).repeat(n, 1)
        zeros = torch.zeros(n, 69)
        state = HumanoidState(pos, rot, torch.zeros(n, 3), torch.zeros(n, 3), zeros, zeros)
        return EpisodeStart(state, zeros, torch.zeros(n, dtype=torch.float64), {"variant": torch.zeros(n, dtype=torch.long)})

    def observe(self, readout, rows=None):
        r = readout if rows is None else type(readout)(**{k: v[rows] for k, v in vars(readout).items()})
        proprio = proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
        return {"proprioception": proprio, "goal": torch.full((proprio.shape[0], 1), 0.1)}

    def evaluate(self, readout, actions, prev_action):
        from hetskills_runtime.env.task import TaskStep

        height = readout.body_pos[:, 0, 2]
        return TaskStep(height, {"height": height}, height < 0.6, torch.zeros_like(height, dtype=torch.bool))

    def end(self, episode, terminated):
        self.ends += len(terminated)

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


def test_the_batched_env_runs_a_task_it_does_not_know():
    from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
    from hetskills_runtime.env.gym_env import SkillVectorEnv

    env = BatchedEnv(StandTask(), EnvConfig(num_envs=2, max_episode_seconds=0.2))
    obs = env.reset()
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "goal": 1, "history": 69} == env.observation_sizes
    for _ in range(6):  # zero PD targets: the humanoid stands a little while; the 0.2 s limit ends every episode
        obs, reward, terminated, truncated, info = env.step(torch.zeros(2, 69))
        assert reward.shape == (2,) and set(info["reward_terms"]) == {"height"}
    assert env.task.ends >= 2 and float(env.elapsed.max()) < 0.2
    vector = SkillVectorEnv(BatchedEnv(StandTask(), EnvConfig(num_envs=2)))
    flat, info = vector.reset(seed=0)
    assert flat.shape == (2, PROPRIO_DIM + 1 + 69) and set(info) == {"variant"}
    vector.close()
    env.close()
