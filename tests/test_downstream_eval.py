"""``hetskills eval task`` on untrained exported stage-4 checkpoints: the report's fields, success by each task's
rule (a knocked-down strike target, a followed zero-length path), the gate weights and their heatmap, and
``scripts/plot_curves.py`` on a small metrics.jsonl."""

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from downstream_fixtures import fake_encode, tiny_prior
from PIL import Image
from program_fixtures import export_untrained_tracking
from typer.testing import CliRunner

from hetskills_runtime.character import rotations as R
from skill_library import downstream_eval as D

TINY = {"env.num_envs": 2, "model.critic_hidden": [16], "model.hidden": [16], "task.history_window": 6, "task.history_frames": 3}
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def skills(tmp_path_factory):
    """A folder with the untrained tracking skill, shared decoder and untrained strike and path_follow exports."""
    from training.stages.path_follow import PathFollowStage, load_path_follow_config
    from training.stages.strike import StrikeStage, load_strike_config

    tmp = tmp_path_factory.mktemp("downstream_eval")
    root = export_untrained_tracking(tmp / "skills", seed=0)
    common = {**TINY, "skills": str(root)}
    StrikeStage(load_strike_config("training/configs/strike_kick_cpu.yaml", {**common, "runner.out": str(tmp / "strike")}),
                prior=tiny_prior(), encode=fake_encode).export(root)
    PathFollowStage(load_path_follow_config("training/configs/path_follow_cpu.yaml", {**common, "runner.out": str(tmp / "path"),
                                                                                      "task.moving_start_probability": 0.0,
                                                                                      "runner.resume_from": ""}),
                    prior=tiny_prior(), encode=fake_encode).export(root)
    from training.stages.pick_place import load_pick_place_config, pick_place_stage

    for task in ("pick_up", "carry_to"):  # carry_to: its manifest builds the env
        cfg = load_pick_place_config(task, f"training/configs/{task}_cpu.yaml", {**common, "runner.out": str(tmp / task),
                                                                                   "runner.resume_from": ""})
        pick_place_stage(task, cfg, prior=tiny_prior(), encode=fake_encode).export(root)
    return root


def _run(skill, root, manifest_edit=None, episodes=2, max_seconds=0.5, options=None, seed=0):
    policy, manifest = D.load_downstream_policy(skill, root)
    if manifest_edit:
        manifest_edit(manifest)
    env = D.make_eval_env(skill, manifest, min(2, episodes), seed, max_seconds)
    n = env.num_envs
    opts = options(n) if options else None
    return D.evaluate_downstream(policy, env, skill, episodes, D.prompt_labels(list(policy.part_names), manifest), opts)


def test_the_command_reports_on_an_untrained_strike_checkpoint_and_draws_the_gates(skills, tmp_path):
    from hetskills_runtime.cli import app

    out, png = tmp_path / "strike.json", tmp_path / "gates.png"
    res = CliRunner().invoke(app, ["eval", "task", "strike", "--episodes", "3", "--num-envs", "2", "--max-seconds", "0.4",
                                   "--skills", str(skills), "--json", str(out), "--gates", str(png)])
    assert res.exit_code == 0, res.output
    assert "success rate" in res.output and "mean episode reward" in res.output and "failures" in res.output
    report = json.loads(out.read_text())
    for key in ("skill", "rule", "episodes", "success_rate", "mean_reward", "mean_length_steps", "mean_length_s", "reasons",
                "wall_time_s", "episode_results", "gates"):
        assert key in report
    assert report["skill"] == "strike" and report["episodes"] == 3 and len(report["episode_results"]) == 3
    assert sum(report["reasons"].values()) == 3 and set(report["reasons"]) == set(D.REASONS)
    assert [e["index"] for e in report["episode_results"]] == [0, 1, 2]
    assert all(1 <= e["length"] <= 12 for e in report["episode_results"])  # 0.4 s at 30 Hz
    assert report["mean_length_steps"] == pytest.approx(sum(e["length"] for e in report["episode_results"]) / 3)
    assert report["mean_reward"] == pytest.approx(sum(e["reward"] for e in report["episode_results"]) / 3)
    assert report["success_rate"] == pytest.approx(sum(e["success"] for e in report["episode_results"]) / 3)
    # the gate weights: every step of episode 0, parts x M, each part's weights a distribution
    gates = report["gates"]
    assert gates["parts"] == ["arm", "body"] and gates["prompts"]["arm"][0] == "a person does a high kick with their right leg"
    steps = report["episode_results"][0]["length"]
    for p in gates["parts"]:
        assert len(gates["weights"][p]) == steps and all(len(a) == 3 and sum(a) == pytest.approx(1, abs=1e-4) for a in gates["weights"][p])
    # the heatmap: 6 rows (2 parts x 3 prompts) of CELL_H, a column of cell_w per step, coloured by the weight
    img = Image.open(png)
    cell_w = max(1, min(6, 1600 // steps))
    assert img.size[1] == D.TOP + 6 * D.CELL_H + D.BOTTOM
    left = img.size[0] - steps * cell_w - D.PAD - D.BAR_W
    assert left > 100  # the prompt labels
    t = steps - 1
    for p, m in (("arm", 0), ("arm", 2), ("body", 1)):
        k = {"arm": 0, "body": 3}[p] + m
        pixel = img.getpixel((left + t * cell_w, D.TOP + k * D.CELL_H + D.CELL_H // 2))
        assert pixel == D.colour(gates["weights"][p][t][m])


def test_the_gates_of_a_chosen_episode_are_kept(skills, tmp_path):
    from hetskills_runtime.cli import app

    out = tmp_path / "strike.json"
    args = ["eval", "task", "strike", "--episodes", "3", "--num-envs", "2", "--max-seconds", "0.4", "--skills", str(skills)]
    res = CliRunner().invoke(app, [*args, "--json", str(out), "--gates-episode", "2"])
    assert res.exit_code == 0, res.output
    report = json.loads(out.read_text())
    assert report["gates"]["episode"] == 2  # the second episode of slot 0
    assert len(report["gates"]["weights"]["arm"]) == report["episode_results"][2]["length"]
    res = CliRunner().invoke(app, [*args, "--gates-episode", "3"])
    assert res.exit_code != 0 and "--gates-episode must be below --episodes (3), got 3" in res.output


def test_the_command_renders_the_first_episodes_as_a_grid_video(skills, tmp_path):
    import imageio.v2 as imageio

    from hetskills_runtime.cli import app
    from hetskills_runtime.record.replay import grid_shape

    out, mp4 = tmp_path / "strike.json", tmp_path / "strike.mp4"
    res = CliRunner().invoke(app, ["eval", "task", "strike", "--episodes", "3", "--num-envs", "2", "--max-seconds", "0.3",
                                   "--skills", str(skills), "--json", str(out), "--video", str(mp4), "--video-episodes", "2"])
    assert res.exit_code == 0, res.output
    squeezed = "".join(res.output.split())  # rich wraps the line at the terminal's width, at a space or inside the path
    assert f"wrote{mp4}(2episodes" in squeezed
    lengths = [e["length"] for e in json.loads(out.read_text())["episode_results"][:2]]
    reader = imageio.get_reader(mp4, format="FFMPEG")
    try:
        frames = [f for f in reader]
    finally:
        reader.close()
    rows, cols = grid_shape(2)
    assert len(frames) == max(lengths) + 1  # the start, then one frame per control step of the longest episode
    assert frames[0].shape == (rows * 240, cols * 320, 3)
    # the recorder: bounded to the first 2 episodes, the target's pose per frame; the start of each tile differs in the
    # target's place (drawn per episode)
    policy, manifest = D.load_downstream_policy("strike", skills)
    env = D.make_eval_env("strike", manifest, 2, 0, 0.3)
    result = D.evaluate_downstream(policy, env, "strike", 3, video=2)
    tracks = result.recorded.tracks(result.dt)
    assert [t.env for t in tracks] == [0, 1] and [t.num_frames for t in tracks] == [e.length + 1 for e in result.episodes[:2]]
    target = tracks[0].object_qpos["strike_target"]
    assert target.shape == (tracks[0].num_frames, 7)
    assert not torch.allclose(torch.from_numpy(target[0, :2]), torch.from_numpy(tracks[1].object_qpos["strike_target"][0, :2]))
    assert (abs(tracks[0].qpos[0, :2]) < 1e-4).all()  # the humanoid starts at the origin
    with pytest.raises(KeyError):
        result.recorded.frames[2]


def test_the_video_draws_the_mocap_platforms_and_the_path(skills, tmp_path):
    import imageio.v2 as imageio

    policy, manifest = D.load_downstream_policy("carry_to", skills)
    env = D.make_eval_env("carry_to", manifest, 2, 0, 0.2)
    result = D.evaluate_downstream(policy, env, "carry_to", 2, video=2)
    rec = result.recorded
    assert rec.mocap_names and set(rec.paths) == {0, 1}
    track = rec.tracks(result.dt)[0]
    name = rec.mocap_names[0]
    assert track.mocap_pose[name].shape == (track.num_frames, 7) and track.mocap_pose[name][0, 2] > -10  # placed, not the far default
    shown = D.render_episode_video(result, tmp_path / "carry.mp4")
    reader = imageio.get_reader(tmp_path / "carry.mp4", format="FFMPEG")
    try:
        assert sum(1 for _ in reader) == shown["frames"] == max(e.length for e in result.episodes) + 1
    finally:
        reader.close()


def _lying_target(n):
    axis = torch.tensor([1.0, 0.0, 0.0]).expand(n, 3)
    return {"target_pos": torch.tensor([[1.0, 0.0, 0.15]]).expand(n, 3).clone(),
            "target_rot": R.quat_from_axis_and_angle(axis, torch.full((n,), math.pi / 2)), "heading": torch.zeros(n)}


def _standing_target(n):
    return {"target_pos": torch.tensor([[6.0, 0.0, 0.0]]).expand(n, 3).clone(), "heading": torch.zeros(n)}


def test_strike_success_is_a_knocked_down_target(skills):
    down = _run("strike", skills, episodes=3, max_seconds=0.3, options=_lying_target)
    assert down.success_rate == 1.0 and down.reasons()["success"] == 3
    upright = _run("strike", skills, episodes=3, max_seconds=0.3, options=_standing_target)
    assert upright.success_rate == 0.0 and upright.reasons()["timeout"] == 3  # standing 0.3 s, 6 m away: the time limit
    assert all(e.length == 9 for e in upright.episodes)


def test_strike_reports_success_per_start_distance(skills):
    down, far = (_run("strike", skills, episodes=3, max_seconds=0.3, options=o) for o in (_lying_target, _standing_target))
    assert all(abs(e.start_target_distance - 1.0) < 0.1 for e in down.episodes)  # the root starts at the origin
    assert all(abs(e.start_target_distance - 6.0) < 0.1 for e in far.episodes)
    near_bin, mid_bin, far_bin = down.by_start_distance()
    assert (near_bin["from_m"], near_bin["to_m"], near_bin["episodes"], near_bin["successes"]) == (0.5, 3.0, 3, 3)
    assert mid_bin["episodes"] == far_bin["episodes"] == 0
    far_bins = far.by_start_distance()
    assert far_bins[2]["episodes"] == 3 and far_bins[2]["successes"] == 0 and far_bins[2]["reasons"] == {"timeout": 3}
    assert far.to_dict()["by_start_distance"] == far_bins
    rows = dict(D.summary_rows(far))
    assert rows["  start distance 6-10 m"] == "0.0% (0/3); timeout 3"
    assert _run("pick_up", skills, episodes=1, max_seconds=0.1).by_start_distance() is None  # no bins in its rule


def test_path_follow_success_is_the_paths_end_reached_close(skills):
    def short_hold(manifest):
        manifest["training"]["config"]["task"]["hold_seconds"] = 0.1

    def zero_path(n):  # the target is at the path's end from the start, on the root
        return {"points": torch.zeros(n, 5, 2), "speed": torch.ones(n), "heading": torch.zeros(n)}

    done = _run("path_follow", skills, short_hold, episodes=2, max_seconds=1.0, options=zero_path)
    assert done.success_rate == 1.0 and all(e.length == 3 and e.mean_target_distance < 0.1 for e in done.episodes)
    drawn = _run("path_follow", skills, episodes=2, max_seconds=0.3)  # random 5-10 m paths: the target is still on its way
    assert drawn.success_rate == 0.0 and drawn.reasons()["timeout"] == 2
    assert done.closely_followed() == {"mean_distance_below_m": 0.5, "episodes": 2, "rate": 1.0}
    rule = D.RULES["path_follow"]
    assert D.episode_success(rule, True, True, False, False)
    assert not D.episode_success(rule, True, False, False, False)  # ended before the path's end
    assert not D.episode_success(rule, True, True, True, False)  # terminated (lost or fell)
    assert not D.episode_success(rule, True, True, False, True)  # a fault
    trailing = D.DownstreamEval("path_follow", rule.text, [D.EpisodeResult(0, True, "success", 1.0, 10, 0.7),
                                                          D.EpisodeResult(1, True, "success", 1.0, 10, 0.3),
                                                          D.EpisodeResult(2, False, "lost", 1.0, 10, 0.2)], 1 / 30, 0.0,
                                close_mean_distance=rule.close_mean_distance)
    assert trailing.success_rate == 2 / 3  # a success a metre behind still reaches the end without terminating
    assert trailing.closely_followed()["episodes"] == 1  # only the one within 0.5 m on average
    assert D.RULES["strike"].close_mean_distance is None and drawn.closely_followed()["episodes"] == 0
    assert D.failure_reason(False, True, True, False, False) == "fall" and D.failure_reason(False, True, False, False, False) == "lost"
    assert D.failure_reason(False, False, False, False, True) == "missed" and D.failure_reason(False, False, False, False, False) == "timeout"


def test_path_follow_reports_how_directly_the_root_moves_at_the_target(skills):
    v = torch.tensor([[1.0, 0.0], [0.0, 2.0], [-1.0, 0.0], [0.0, 0.0]])
    cos = D.toward_target(v, torch.zeros(4, 2), torch.tensor([[3.0, 0.0]]).expand(4, 2))
    assert torch.allclose(cos, torch.tensor([1.0, 0.0, -1.0, 0.0]))  # at it, across, away, standing
    path = _run("path_follow", skills, episodes=2, max_seconds=0.3).to_dict()["following"]
    assert path["mean_root_speed_mps"] >= 0 and -1 <= path["mean_toward_target_cos"] <= 1
    strike = _run("strike", skills, episodes=2, max_seconds=0.1).to_dict()["following"]
    assert strike == {"mean_root_speed_mps": None, "mean_toward_target_cos": None}  # no moving target


def test_pick_up_and_carry_to_success_by_their_rules(skills):
    def high_platform(n):  # the box's lowest corner starts above the 0.8 m lift target
        return {"distance": torch.full((n,), 1.0), "direction": torch.zeros(n), "surface": torch.full((n,), 0.85),
                "heading": torch.zeros(n), "box_yaw": torch.zeros(n)}

    def low_platform(n):
        return {**high_platform(n), "surface": torch.full((n,), 0.2)}

    assert _run("pick_up", skills, episodes=2, max_seconds=0.2, options=high_platform).success_rate == 1.0
    low = _run("pick_up", skills, episodes=2, max_seconds=0.2, options=low_platform)
    assert low.success_rate == 0.0 and low.reasons()["timeout"] == 2

    # carry-to on its env's start state (the untrained arms let go of the box within a step, so not by running it):
    # on a zero-length path the target is at its end on the root and the box is held: met; a path ahead, the box
    # dropped, or the hands away: not.
    _, manifest = D.load_downstream_policy("carry_to", skills)
    env = D.make_eval_env("carry_to", manifest, 2, 0)
    going = SimpleNamespace(terminated=torch.zeros(2, dtype=torch.bool))
    env.reset(None, {"points": torch.zeros(2, 3, 2), "speed": torch.ones(2), "heading": torch.zeros(2)})
    r = env.readout
    assert D.carry_to_met(env.task, r, going).tolist() == [True, True]
    assert D.carry_to_met(env.task, r, SimpleNamespace(terminated=torch.tensor([True, False]))).tolist() == [False, True]
    low = SimpleNamespace(**{k: getattr(r, k) for k in ("body_pos", "object_rot")}, object_pos=r.object_pos.clone())
    low.object_pos[0, 0, 2] = 0.2
    assert D.carry_to_met(env.task, low, going).tolist() == [False, True]
    apart = SimpleNamespace(**{k: getattr(r, k) for k in ("object_pos", "object_rot")}, body_pos=r.body_pos.clone())
    apart.body_pos[1] += torch.tensor([0.0, 0.0, 0.4])  # the whole body 0.4 m up: the hands off the box, the root still near
    assert D.carry_to_met(env.task, apart, going).tolist() == [True, False]
    env.reset()  # drawn paths 2-6 m ahead: the target is not at the end yet
    assert not D.carry_to_met(env.task, env.readout, going).any()
    env.close()


def test_the_pick_place_rules_on_hand_built_states():
    from skill_library.pick_place.task_pick_up import PickUpTaskConfig

    n = 2
    task = SimpleNamespace(cfg=PickUpTaskConfig(), box_size=torch.tensor([0.4, 0.3, 0.3]),
                           box_pose=lambda r: (r.object_pos[:, 0], r.object_rot[:, 0]))
    r = SimpleNamespace(object_pos=torch.tensor([[[0.0, 0.0, 0.96]], [[0.0, 0.0, 0.9]]]),
                        object_rot=torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(n, 1, 4))
    assert D.pick_up_met(task, r, None).tolist() == [True, False]  # lowest corners at 0.81 and 0.75 m
    placed = SimpleNamespace(info={"placed": torch.tensor([False, True])})
    assert D.put_down_met(None, None, placed).tolist() == [False, True]
    assert set(D.RULES) == set(D.SKILLS) == {"path_follow", "strike", "pick_up", "carry_to", "put_down"}


def test_plot_curves_draws_reward_against_samples(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import plot_curves
    finally:
        sys.path.pop(0)
    for k, name in enumerate(("run_a", "run_b")):
        run = tmp_path / name
        run.mkdir()
        rows = [{"iteration": i + 1, "samples": 512 * (i + 1), "episode_reward": 0.5 * i + k, "episode_length": 10} for i in range(8)]
        rows.insert(3, {"iteration": 99, "samples": 2000})  # no episode ended: skipped
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert plot_curves.read_curve(tmp_path / "run_a")[:2] == [(512.0, 0.0), (1024.0, 0.5)]
    out = tmp_path / "curves.png"
    assert plot_curves.main([str(tmp_path / "run_a"), str(tmp_path / "run_b"), "--out", str(out), "--smooth", "2"]) == 0
    img = Image.open(out).convert("RGB")
    assert img.size == (plot_curves.WIDTH, plot_curves.HEIGHT)
    colours = {c for _, c in img.getcolors(1 << 20)}
    assert plot_curves.COLOURS[0] in colours and plot_curves.COLOURS[1] in colours  # both runs' lines (and legend)
    assert plot_curves.nice_ticks(0, 4096)[-1] >= 4096 and plot_curves.tick_label(2_500_000) == "2.5M"


def test_eval_task_names_the_tasks_it_knows():
    from typer.testing import CliRunner

    from hetskills_runtime.cli import app

    res = CliRunner().invoke(app, ["eval", "task", "dance"])
    assert res.exit_code == 2
    assert "NAME must be one of path_follow, strike, pick_up, carry_to, put_down, got 'dance'" in res.output


def test_moving_starts_are_only_for_path_follow():
    from skill_library.downstream_eval import make_eval_env

    with pytest.raises(ValueError, match="--moving-starts is for path_follow; strike episodes start as its task does"):
        make_eval_env("strike", {}, num_envs=2, seed=0, moving_starts=0.5)
