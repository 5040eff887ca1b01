"""Distill (DAgger from a frozen teacher): the action loss, the rollout the student drives, and one
update of a linear student towards a linear teacher that shares its frozen decoder."""

import pytest
import torch
from torch import nn

from training.algorithms.distill import Distill, DistillConfig, action_loss
from training.algorithms.regularisers import LatentMagnitude

OBS, ACT, PARTS, LAT, ENVS = 4, 3, 2, 2, 3


def test_action_loss_is_the_mean_l2_norm_not_squared():
    a = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    a_hat = torch.tensor([[0.0, 0.0], [0.0, 1.0]])
    assert float(action_loss(a, a_hat)) == pytest.approx((5 + 1) / 2)


def test_config_defaults_follow_the_paper():
    cfg = DistillConfig()
    assert (cfg.lr, cfg.lambda_mr, cfg.lambda_ar, cfg.ar_phi) == (2e-5, 1e-3, 5e-3, 0.99)


class LatentPolicy(nn.Module):
    """A linear prior obs -> latents, decoded by a decoder (shared between student and teacher)."""

    def __init__(self, prior: nn.Module, decoder: nn.Module):
        super().__init__()
        self.prior, self.decoder = prior, decoder

    def forward(self, obs):
        z = self.prior(obs)
        return self.decoder(torch.cat([obs, z], -1)), z


class Teacher(LatentPolicy):
    def forward(self, obs):
        return super().forward(obs)[0]


def make(cfg: DistillConfig, **kwargs):
    torch.manual_seed(0)
    decoder = nn.Linear(OBS + PARTS * LAT, ACT)
    student = LatentPolicy(nn.Linear(OBS, PARTS * LAT), decoder)
    teacher = Teacher(nn.Linear(OBS, PARTS * LAT), decoder)
    algo = Distill(student, teacher, cfg, ENVS, OBS, ACT, PARTS * LAT, num_parts=PARTS, frozen=[decoder], **kwargs)
    return algo, student, teacher, decoder


def env_step(obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Toy dynamics: the next state depends on the action taken."""
    return torch.tanh(0.8 * obs + torch.cat([action, action[:, :1]], -1))


def collect(algo: Distill, done_at=None) -> list[torch.Tensor]:
    obs = torch.randn(ENVS, OBS, generator=torch.Generator().manual_seed(1))
    actions = []
    for t in range(algo.cfg.steps_per_env):
        action = algo.act(obs)
        actions.append(action)
        done = torch.zeros(ENVS, dtype=torch.bool)
        if done_at is not None and t == done_at:
            done[0] = True
        algo.process_env_step(None, done, torch.zeros_like(done))
        obs = env_step(obs, action)
    return actions


def stored_action_loss(algo: Distill) -> float:
    with torch.no_grad():
        obs = algo.storage.obs.flatten(0, 1)
        return float(action_loss(algo.student(obs)[0], algo.storage.teacher_actions.flatten(0, 1)))


def test_the_student_drives_the_rollout_and_the_teacher_labels_it():
    algo, student, teacher, _ = make(DistillConfig(steps_per_env=4, lambda_ar=0.0))
    actions = collect(algo, done_at=1)
    st = algo.storage
    with torch.no_grad():
        for t in range(4):
            assert torch.equal(actions[t], student(st.obs[t])[0])
            assert torch.equal(st.teacher_actions[t], teacher(st.obs[t]))
            if t > 0:
                assert torch.equal(st.obs[t], env_step(st.obs[t - 1], actions[t - 1]))
    assert st.has_prev[:, 0].tolist() == [0.0, 1.0, 0.0, 1.0]  # new episode after step 1's done
    assert st.has_prev[1:, 1:].eq(1).all() and st.has_prev[0].eq(0).all()
    with torch.no_grad():
        assert torch.equal(st.prev_latents[1], student(st.obs[0])[1])
    with pytest.raises(RuntimeError, match="full"):
        algo.act(st.obs[0])


def test_one_update_moves_the_student_towards_the_frozen_teacher():
    algo, student, teacher, decoder = make(DistillConfig(steps_per_env=8, epochs=4, minibatches=2, lr=1e-2))
    frozen_before = {k: v.clone() for k, v in teacher.state_dict().items()}  # the teacher's prior and the shared decoder
    prior_before = [p.clone() for p in student.prior.parameters()]
    assert {id(p) for p in algo.optimizer.param_groups[0]["params"]} == {id(p) for p in student.prior.parameters()}
    collect(algo)
    before = stored_action_loss(algo)
    stats = algo.update()
    after = stored_action_loss(algo)

    assert after < before
    assert set(stats) == {"loss", "action_loss", "latent_magnitude", "latent_ar"}
    assert any(not torch.equal(p, q) for p, q in zip(student.prior.parameters(), prior_before))
    for name, value in teacher.state_dict().items():
        assert torch.equal(value, frozen_before[name]), name
    assert all(p.grad is None for p in teacher.parameters())  # includes the decoder
    assert all(p.grad is None for p in decoder.parameters())
    assert algo.storage.step == 0


def test_loss_adds_weighted_regularisers():
    algo, student, _, _ = make(DistillConfig(steps_per_env=2), regularisers=[LatentMagnitude(0.5)])
    collect(algo)
    mb = {"obs": algo.storage.obs[1], "teacher_actions": algo.storage.teacher_actions[1],
          "prev_latents": algo.storage.prev_latents[1], "has_prev": algo.storage.has_prev[1]}
    out = {k: v.detach() for k, v in algo.loss(mb).items()}
    with torch.no_grad():
        action, z = student(mb["obs"])
    expected_action = (action - mb["teacher_actions"]).norm(dim=-1).mean()
    assert list(out) == ["loss", "action_loss", "latent_magnitude"]
    assert float(out["action_loss"]) == pytest.approx(float(expected_action))
    assert float(out["latent_magnitude"]) == pytest.approx(float((z**2).sum(-1).mean()))
    assert float(out["loss"]) == pytest.approx(float(expected_action + 0.5 * (z**2).sum(-1).mean()))


def test_a_student_without_trainable_parameters_is_refused():
    decoder = nn.Linear(OBS + PARTS * LAT, ACT)
    prior = nn.Linear(OBS, PARTS * LAT)
    with pytest.raises(ValueError, match="no trainable"):
        Distill(LatentPolicy(prior, decoder), lambda o: torch.zeros(len(o), ACT), DistillConfig(), ENVS, OBS, ACT, PARTS * LAT,
                frozen=[prior, decoder])


def test_a_policy_teacher_returning_action_and_latents_is_labelled_by_its_action():
    torch.manual_seed(0)
    decoder = nn.Linear(OBS + PARTS * LAT, ACT)
    student, tracker = LatentPolicy(nn.Linear(OBS, PARTS * LAT), decoder), LatentPolicy(nn.Linear(OBS, PARTS * LAT), decoder)
    algo = Distill(student, tracker, DistillConfig(steps_per_env=1), ENVS, OBS, ACT, PARTS * LAT, num_parts=PARTS)
    obs = torch.randn(ENVS, OBS)
    algo.act(obs)
    with torch.no_grad():
        assert torch.equal(algo.storage.teacher_actions[0], tracker(obs)[0])
    assert not any(p.requires_grad for p in decoder.parameters())  # frozen with the teacher that shares it


def test_observation_groups_are_stored_apart_and_the_teacher_reads_its_privileged_group():
    """As in stages 2-3: the student reads proprioception and its goal; the teacher, the reference future."""
    from hetskills_runtime.env.observation import Observation

    torch.manual_seed(0)
    decoder = nn.Linear(OBS + PARTS * LAT, ACT)
    prior = nn.Linear(OBS, PARTS * LAT)

    def student_fn(obs):
        z = prior(obs["goal"])
        return decoder(torch.cat([obs["proprioception"], z], -1)), z

    student = nn.Module()
    student.prior, student.forward = prior, student_fn
    teacher = lambda future: future.sum(-1, keepdim=True).expand(-1, ACT)  # noqa: E731
    sizes = {"proprioception": OBS, "goal": OBS}
    algo = Distill(student, teacher, DistillConfig(steps_per_env=2, epochs=1, minibatches=1), ENVS, sizes, ACT, PARTS * LAT,
                   num_parts=PARTS, frozen=[decoder])
    obs = Observation(proprioception=torch.ones(ENVS, OBS), goal=torch.zeros(ENVS, OBS))
    future = torch.arange(ENVS * 3, dtype=torch.float32).reshape(ENVS, 3)
    for _ in range(2):
        algo.act(obs, future)
        algo.process_env_step(None, torch.zeros(ENVS, dtype=torch.bool), torch.zeros(ENVS, dtype=torch.bool))
    stored = algo.storage.obs
    assert set(stored) == {"proprioception", "goal"} and stored["proprioception"].shape == (2, ENVS, OBS)
    assert torch.equal(stored["goal"], torch.zeros(2, ENVS, OBS))
    assert torch.equal(algo.storage.teacher_actions[0, :, 0], future.sum(-1))  # labelled from the privileged input
    stats = algo.update()
    assert stats["action_loss"] > 0


def test_update_fraction_labels_and_trains_on_a_random_share_of_the_rollout():
    algo, student, teacher, _ = make(DistillConfig(steps_per_env=40, epochs=1, minibatches=2, update_fraction=0.25))
    labelled_rows = []
    real_forward = teacher.forward
    teacher.forward = lambda obs: (labelled_rows.append(len(obs)), real_forward(obs))[1]
    collect(algo)
    st = algo.storage
    share = float(st.labelled.float().mean())
    assert 0.1 < share < 0.45  # 40 steps x 3 envs at 0.25
    assert sum(labelled_rows) == int(st.labelled.sum())  # the teacher saw the labelled rows only
    with torch.no_grad():
        assert torch.allclose(st.teacher_actions[st.labelled], real_forward(st.obs[st.labelled]))
    assert st.teacher_actions[~st.labelled].eq(0).all()
    batches = list(st.minibatches(2, torch.Generator().manual_seed(0)))
    rows = torch.cat([mb["obs"] for mb in batches])
    labelled_obs = {tuple(r.tolist()) for r in st.obs[st.labelled]}
    assert len(rows) == 2 * (int(st.labelled.sum()) // 2)
    assert {tuple(r.tolist()) for r in rows} <= labelled_obs and len({tuple(r.tolist()) for r in rows}) == len(rows)
    assert set(algo.update()) >= {"loss", "action_loss"}
    with pytest.raises(ValueError, match="update_fraction"):
        DistillConfig(update_fraction=0.0)
