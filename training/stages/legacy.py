"""Reading stage-1 configs of before the config tree (the flat form that committed checkpoints and
manifests still hold), so every resume point and export stays loadable."""

from __future__ import annotations

from skill_library.tracking.rewards import upgrade_reward_config

# flat key -> (section, key in the section)
_FLAT_KEYS = {
    "library": ("data", "library"), "split": ("data", "split"), "exclude_content": ("data", "exclude_content"),
    "num_envs": ("env", "num_envs"), "backend": ("env", "backend"), "max_episode_seconds": ("env", "max_episode_seconds"),
    "sim": ("env", "sim"),
    "rsi_probability": ("task", "rsi_probability"), "termination_distance": ("task", "termination_distance"),
    "reward": ("task", "reward"),
    "encoder": ("model", "encoder"), "decoder": ("model", "decoder"), "critic_hidden": ("model", "critic_hidden"),
    "ppo": ("algorithm", None),
    "iterations": ("runner", "iterations"), "checkpoint_minutes": ("runner", "checkpoint_minutes"), "out": ("runner", "out"),
    "resume_from": ("runner", "resume_from"), "init_from": ("runner", "init_from"), "device": ("runner", "device"),
    "torch_threads": ("runner", "torch_threads"), "update_threads": ("runner", "update_threads"),
    "policy_average_decay": ("runner", "policy_average_decay"),
    "warmstart_env_steps": ("warmstart", "env_steps"), "warmstart_epochs": ("warmstart", "epochs"),
}


def upgrade_stage1_config(data: dict) -> dict:
    """A stage-1 config dict in the tree form; a tree is returned as is (its reward upgraded)."""
    if not isinstance(data, dict):
        return data
    flat = [k for k in data if k in _FLAT_KEYS]
    out: dict = {k: v for k, v in data.items() if k not in _FLAT_KEYS}
    for key in flat:
        section, name = _FLAT_KEYS[key]
        node = out.setdefault(section, {})
        if name is None:
            node.update(data[key])
        elif isinstance(node.get(name), dict) and isinstance(data[key], dict):
            node[name] = {**node[name], **data[key]}  # e.g. --set decoder.num_parts=5 onto the tree's model.decoder
        else:
            node[name] = data[key]
    if flat and "encoder" in out.get("model", {}):
        out.setdefault("task", {}).setdefault("future_frames", out["model"]["encoder"].get("future_frames", 2))
    reward = out.get("task", {}).get("reward")
    if isinstance(reward, dict):
        out["task"]["reward"] = upgrade_reward_config(reward)
    return out
