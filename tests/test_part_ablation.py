"""The 1/2/5-part ablation is a config change: the same trainer, one controller per part,
each writing only its own part's hinges."""

import pytest
import torch
from trainer_fixtures import TINY as TINY_NETWORKS
from trainer_fixtures import still_library

from hetskills_runtime.character.skeleton import NUM_DOFS, part_dof_indices
from training.stages.tracking import TrackingStage, load_train_config

TINY = {**TINY_NETWORKS, "model.decoder.latent_dim": 8, "model.encoder.latent_dim": 8}


@pytest.fixture(scope="module")
def library():
    return still_library()


@pytest.mark.parametrize("num_parts", [1, 2, 5])
def test_parts_partition_the_hinges(num_parts):
    dofs = [d for part in part_dof_indices(num_parts).values() for d in part]
    assert sorted(dofs) == list(range(NUM_DOFS))


@pytest.mark.parametrize("num_parts", [1, 2, 5])
def test_each_part_latent_moves_only_its_own_hinges(library, tmp_path, num_parts):
    overrides = {**TINY, "model.decoder.num_parts": num_parts, "model.encoder.num_parts": num_parts, "runner.out": str(tmp_path)}
    trainer = TrackingStage(load_train_config(None, overrides), library)
    trainer.train(1)
    assert trainer.runner.iteration == 1
    policy = trainer.policy
    assert policy.decoder.part_names == list(part_dof_indices(num_parts))
    obs = trainer.env.reset()
    with torch.no_grad():
        action, z = policy(obs)
        assert action.shape == (2, NUM_DOFS) and z.shape == (2, num_parts * 8)
        proprio = obs["proprioception"]
        latents = policy.encoder(obs)
        for part, dofs in policy.decoder.parts.items():
            moved = dict(latents)
            moved[part] = latents[part] + 1.0
            changed = (policy.decoder(proprio, moved) - policy.decoder(proprio, latents)).abs().amax(0) > 0
            assert changed[dofs].any(), part
            others = torch.ones(NUM_DOFS, dtype=torch.bool)
            others[dofs] = False
            assert not changed[others].any(), f"{part}'s latent moved hinges of other parts"


def test_encoder_and_decoder_must_agree_on_parts(library, tmp_path):
    overrides = {**TINY, "model.decoder.num_parts": 5, "model.encoder.num_parts": 2, "runner.out": str(tmp_path)}
    with pytest.raises(ValueError, match=r"model\.encoder\.num_parts \(2\) != model\.decoder\.num_parts \(5\)"):
        TrackingStage(load_train_config(None, overrides), library)


def test_unsupported_part_count_names_the_choices():
    with pytest.raises(ValueError, match=r"num_parts must be one of \[1, 2, 5\], got 3"):
        part_dof_indices(3)


def test_encoder_and_decoder_must_agree_on_latent_size(library, tmp_path):
    overrides = {**TINY, "model.encoder.latent_dim": 16, "runner.out": str(tmp_path)}
    with pytest.raises(ValueError, match=r"model\.encoder\.latent_dim \(16\) != model\.decoder\.latent_dim \(8\); set both"):
        TrackingStage(load_train_config(None, overrides), library)


def test_resuming_a_two_part_checkpoint_into_five_parts_names_the_difference(library, tmp_path):
    two = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "two")}), library)
    two.train(1)
    two.runner.save_resume_point(tmp_path / "two.pt")
    five = {**TINY, "model.decoder.num_parts": 5, "model.encoder.num_parts": 5, "runner.out": str(tmp_path / "five"), "runner.resume_from": str(tmp_path / "two.pt")}
    trainer = TrackingStage(load_train_config(None, five), library)
    with pytest.raises(ValueError, match=r"two\.pt: its networks differ from the config's \(model\.encoder\.num_parts: checkpoint 2, "
                                         r"config 5; model\.decoder\.num_parts: checkpoint 2, config 5\); .*--set runner\.resume_from="):
        trainer.runner.resume()
    assert trainer.runner.iteration == 0  # nothing half-loaded
    fresh = TrackingStage(load_train_config(None, {**five, "runner.resume_from": ""}), library)
    assert not fresh.runner.resume()
