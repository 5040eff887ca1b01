"""VR tracking from recorded headset data: the three-point file loader (.npz, .csv), the file-backed
schedule of a ``vr_tracking`` unit, and such a unit run by the executor."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import body_index
from hetskills_runtime.motion.three_point import CSV_COLUMNS, POINTS, ThreePointError, load_three_point
from hetskills_runtime.program.compile import CompileError
from hetskills_runtime.program.models import VRTrackingUnit
from skill_library.vr_tracking.encoder import VRTrackingEncoder, VRTrackingEncoderConfig
from skill_library.vr_tracking.file_schedule import FileSchedule
from skill_library.vr_tracking.goal import TRACKED, sparse_goal
from skill_library.vr_tracking.skill import VRTrackingSkill

FPS = 30.0
HEAD = body_index("Head")
Z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)


def yaw_quat(angle) -> np.ndarray:
    a = torch.as_tensor(angle, dtype=torch.float64)
    return R.quat_from_axis_and_angle(Z.expand(a.shape + (3,)), a).numpy()


def poses(time: np.ndarray, head_xyz=None, head_quat=None) -> np.ndarray:
    """(T, 3, 7): the head at ``head_xyz`` (default: standing height, still) turned by ``head_quat``, the
    hands at fixed offsets with their own small turns."""
    t = len(time)
    out = np.zeros((t, 3, 7))
    out[:, 0, :3] = head_xyz if head_xyz is not None else [0.0, 0.0, 1.6]
    out[:, 1, :3] = [0.2, 0.3, 1.0] + 0.1 * np.sin(time)[:, None]
    out[:, 2, :3] = [0.2, -0.3, 1.0]
    out[:, 0, 3:] = head_quat if head_quat is not None else [1.0, 0.0, 0.0, 0.0]
    out[:, 1, 3:] = yaw_quat(0.5 * time)
    out[:, 2, 3:] = yaw_quat(-0.3 * np.ones(t))
    return out


def write_csv(path, time, pose, cells=None) -> str:
    rows = [",".join(CSV_COLUMNS)]
    for i, (s, p) in enumerate(zip(time, pose)):
        values = [repr(float(s))] + [repr(float(v)) for v in p.reshape(-1)]
        for (row, column), text in (cells or {}).items():
            if row == i:
                values[CSV_COLUMNS.index(column)] = text
        rows.append(",".join(values))
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def write_npz(path, pose, **timing) -> str:
    np.savez(path, **{name: pose[:, p] for p, name in enumerate(POINTS)}, **timing)
    return str(path)


# -- the loader --------------------------------------------------------------------------------
def test_a_csv_and_an_npz_with_the_same_poses_load_to_the_same_resampled_trajectory(tmp_path):
    time = np.arange(0.0, 2.0 + 1e-9, 1 / 24)  # a 24 Hz recording, resampled to the 30 Hz control rate
    pose = poses(time, np.stack([np.sin(time), np.cos(time), 1.6 + 0.05 * time], -1), yaw_quat(0.8 * time))
    pose[:, 0, 3:] *= 2.0  # quaternions are normalised on load
    loaded = [load_three_point(write_csv(tmp_path / "a.csv", time + 5.0, pose), FPS),  # time counts from the first sample
              load_three_point(write_npz(tmp_path / "b.npz", pose, fps=24.0), FPS),
              load_three_point(write_npz(tmp_path / "c.npz", pose, time=time), FPS)]
    for other in loaded[1:]:
        for name in ("pos", "rot", "vel", "angvel"):
            torch.testing.assert_close(getattr(other, name), getattr(loaded[0], name), atol=1e-5, rtol=0)
    motion = loaded[0]
    assert motion.pos.shape == (61, 3, 3) and motion.rot.shape == (61, 3, 4) and motion.duration == pytest.approx(2.0)
    torch.testing.assert_close(motion.rot.norm(dim=-1), torch.ones(61, 3))
    # Linear in position, slerp in rotation, between the recorded samples.
    grid = np.arange(61) / FPS
    expected = np.stack([np.interp(grid, time, pose[:, 0, c]) for c in range(3)], -1)
    np.testing.assert_allclose(motion.pos[:, 0].numpy(), expected, atol=1e-5)
    dot = (motion.rot[:, 0].double() * torch.from_numpy(yaw_quat(0.8 * grid))).sum(-1).abs()
    assert (dot > 1 - 1e-6).all()
    # The interpolated query of the schedule lands on the grid frames.
    pos, rot, _, _ = motion.state([10 / FPS, 0.5 / FPS, 99.0])
    torch.testing.assert_close(pos[0], motion.pos[10])
    torch.testing.assert_close(pos[1], (motion.pos[0] + motion.pos[1]) / 2)
    torch.testing.assert_close(pos[2], motion.pos[-1])


def test_a_head_moving_at_one_metre_per_second_along_x_has_that_velocity(tmp_path):
    time = np.arange(0.0, 1.0 + 1e-9, 0.05)  # 20 Hz
    head = np.stack([time, np.zeros_like(time), np.full_like(time, 1.6)], -1)
    motion = load_three_point(write_csv(tmp_path / "walk.csv", time, poses(time, head)), FPS)
    torch.testing.assert_close(motion.vel[:, 0], torch.tensor([1.0, 0.0, 0.0]).expand(31, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(motion.vel[:, 2], torch.zeros(31, 3))  # the right hand stands still
    torch.testing.assert_close(motion.angvel[:, 0], torch.zeros(31, 3))


def test_a_yaw_of_90_degrees_per_second_gives_that_angular_velocity_about_world_z(tmp_path):
    time = np.arange(0.0, 1.0 + 1e-9, 0.01)
    tilt = R.quat_from_axis_and_angle(torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), torch.tensor(0.4))
    head = R.quat_mul(torch.from_numpy(yaw_quat(0.5 * math.pi * time)), tilt.expand(len(time), 4)).numpy()  # a tilted head turning
    motion = load_three_point(write_npz(tmp_path / "turn.npz", poses(time, head_quat=head), time=time), FPS)
    torch.testing.assert_close(motion.angvel[:, 0], torch.tensor([0.0, 0.0, 0.5 * math.pi]).expand(31, 3), atol=1e-4, rtol=0)
    torch.testing.assert_close(motion.angvel[:, 1], torch.tensor([0.0, 0.0, 0.5]).expand(31, 3), atol=1e-4, rtol=0)


def _bad_csv(tmp_path, cells=None, time=None, rows=5):
    time = np.arange(rows) / 10.0 if time is None else time
    return write_csv(tmp_path / "bad.csv", time, poses(time), cells)


@pytest.mark.parametrize("make, message", [
    (lambda d: _bad_csv(d, {(2, "head_y"): "nan"}), r"bad\.csv: line 4, column head_y: nan is not a finite number"),
    (lambda d: _bad_csv(d, {(3, "left_hand_qx"): "abc"}), r"bad\.csv: line 5, column left_hand_qx: 'abc' is not a number"),
    (lambda d: _bad_csv(d, time=np.array([0.0, 0.1, 0.1, 0.3])), r"bad\.csv: line 4, time: 0\.1 s is not after .*strictly increasing"),
    (lambda d: _bad_csv(d, {(1, c): "0" for c in ("right_hand_qw", "right_hand_qx", "right_hand_qy", "right_hand_qz")}),
     r"bad\.csv: line 3, columns right_hand_qw\.\.right_hand_qz: zero-norm quaternion"),
    (lambda d: _bad_csv(d, rows=1), r"bad\.csv: 1 sample\(s\); expected at least 2"),
    (lambda d: (d / "cols.csv").write_text("time,head_x\n0,0\n") and str(d / "cols.csv"),
     r"cols\.csv: line 1: header has missing head_y, .*expected the 22 columns time,head_x"),
    (lambda d: write_npz(d / "shape.npz", poses(np.zeros(4))[..., :6], fps=30.0),
     r"shape\.npz: array head has shape \(4, 6\) .*expected \(T, 7\)"),
    (lambda d: write_npz(d / "nan.npz", np.where(np.arange(7) == 5, np.nan, poses(np.zeros(4))), fps=30.0),
     r"nan\.npz: row 0, array head column 5: nan is not a finite number"),
    (lambda d: write_npz(d / "one.npz", poses(np.zeros(1)), fps=30.0), r"one\.npz: 1 sample\(s\); expected at least 2"),
    (lambda d: write_npz(d / "timing.npz", poses(np.zeros(4))), r"timing\.npz: expected exactly one of fps .* got neither"),
    (lambda d: write_npz(d / "back.npz", poses(np.zeros(3)), time=np.array([0.0, 0.2, 0.1])),
     r"back\.npz: row 2, time: 0\.1 s is not after the previous sample's 0\.2 s"),
    (lambda d: (d / "head.txt").write_text("0") and str(d / "head.txt"),
     r"head\.txt: unknown extension '\.txt'; expected a \.npz or \.csv"),
    (lambda d: str(d / "absent.csv"), r"absent\.csv: no such file"),
    (lambda d: write_npz(d / "short.npz", poses(np.zeros(2)), time=np.array([0.0, 0.01])),
     r"short\.npz: spans 0\.01 s; expected at least one control step"),
])
def test_bad_files_are_refused_naming_the_file_the_place_and_what_was_expected(tmp_path, make, message):
    with pytest.raises(ThreePointError, match=message):
        load_three_point(make(tmp_path), FPS)


# -- the schedule ------------------------------------------------------------------------------
def standing(n: int, heading: float, xy) -> SimpleNamespace:
    """Identity-pose rows turned to ``heading`` and moved to ``xy`` (the Head straight above the root)."""
    q = torch.from_numpy(yaw_quat(torch.full((n,), heading))).float()
    pos = torch.zeros(n, 24, 3)
    pos[..., :2] = torch.tensor(xy)
    pos[:, :, 2] = 0.9
    pos[:, HEAD, 2] = 1.5
    return SimpleNamespace(body_pos=pos, body_rot=q[:, None].expand(n, 24, 4).clone(), body_vel=torch.zeros(n, 24, 3),
                           body_angvel=torch.zeros(n, 24, 3))


def begin(file, state, **condition) -> FileSchedule:
    unit = VRTrackingUnit.model_validate({"condition": {"file": str(file), **condition}})
    context = SimpleNamespace(state=state, library=None, scene=None, starts_from_previous=False, program_time=0.0, dt=1 / FPS,
                              encoder=None, library_dir=None)
    return VRTrackingSkill().begin(unit, context)


def test_a_file_unit_follows_its_range_speed_and_alignment_and_completes_when_played_out(tmp_path):
    time = np.arange(0.0, 2.0 + 1e-9, 0.1)
    head = np.stack([1.0 + time, np.full_like(time, 2.0), np.full_like(time, 1.6)], -1)  # 1 m/s along +x from (1, 2)
    file = write_csv(tmp_path / "h.csv", time, poses(time, head))
    skill = VRTrackingSkill()
    world = begin(file, standing(2, 0.0, (0.0, 0.0)), align="world", start=0.5, end=1.5, speed=2.0)
    ref = world.reference(0.0, 1)  # file time 0.5 + 2 / 30
    torch.testing.assert_close(ref.body_pos[:, HEAD], torch.tensor([1.5 + 2 / FPS, 2.0, 1.6]).expand(2, 3))
    untracked = torch.ones(24, dtype=torch.bool)
    untracked[TRACKED] = False
    assert ref.body_pos[:, untracked].isnan().all()  # nothing may read the other bodies
    state = standing(2, 0.0, (0.0, 0.0))
    inputs = skill.goal(state, world, 0.0)
    full = SimpleNamespace(**{k: torch.where(getattr(ref, k).isnan(), 0.0, getattr(ref, k)) for k in vars(ref)})
    torch.testing.assert_close(inputs["goal"], sparse_goal(state, full))
    assert inputs["goal"].isfinite().all() and inputs["goal"].shape == (2, 72)
    status = skill.status(state, world, 1 / FPS)
    assert not status.schedule_complete.any() and status.lost.all()  # the head is metres off its target
    skill.goal(state, world, 0.5 - 1 / FPS)  # the step that reaches file time 1.5 at twice the speed
    assert skill.status(state, world, 0.5).schedule_complete.all() and skill.status(state, world, 0.5).progress == 1.0
    # align: character puts the head at start where the character's head is, turned to its heading (heights stay).
    aligned = begin(file, standing(2, 0.5 * math.pi, (3.0, -1.0)), start=0.5)
    first = aligned.reference(-1 / FPS, 1)
    torch.testing.assert_close(first.body_pos[:, HEAD], torch.tensor([3.0, -1.0, 1.6]).expand(2, 3))
    later = aligned.reference(1.0 - 1 / FPS, 1)  # 1 s on: 1 m along the character's heading (+y)
    torch.testing.assert_close(later.body_pos[:, HEAD], torch.tensor([3.0, 0.0, 1.6]).expand(2, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(later.body_vel[:, HEAD], torch.tensor([0.0, 1.0, 0.0]).expand(2, 3), atol=1e-5, rtol=0)
    assert aligned.end == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"start 3 s is not before the end of .*h\.csv \(2 s\)"):
        begin(file, state, start=3.0)


def test_a_relative_file_resolves_against_the_program_folder_given_else_the_working_directory(tmp_path, monkeypatch):
    time = np.arange(3) / 10.0
    write_csv(tmp_path / "rel.csv", time, poses(time))
    monkeypatch.chdir(tmp_path)
    assert begin("rel.csv", standing(1, 0.0, (0, 0))).motion.source == "rel.csv"
    monkeypatch.chdir("/")
    unit = VRTrackingUnit.model_validate({"condition": {"file": "rel.csv"}})
    context = SimpleNamespace(state=standing(1, 0.0, (0, 0)), dt=1 / FPS, program_dir=tmp_path)
    assert VRTrackingSkill().begin(unit, context).motion.source == str(tmp_path / "rel.csv")


# -- the executor ------------------------------------------------------------------------------
PROGRAM = """\
name: vr_file
units:
  - name: follow
    skill: vr_tracking
    condition: {file: headset.csv, align: world}
"""


@pytest.fixture
def vr_skills(tmp_path):
    from hetskills_runtime.skills import load_decoder, register, save_module, skills
    from hetskills_runtime.skills.registry import unregister

    was = "vr_tracking" in skills()
    register(VRTrackingSkill())
    root = export_untrained_tracking(tmp_path / "skills", seed=0)
    _, decoder_manifest = load_decoder(root)
    config = VRTrackingEncoderConfig(hidden=[16])
    save_module(root / "vr_tracking", VRTrackingEncoder(config),
                {"name": "vr_tracking", "kind": "skill", "condition": "vr_tracking", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    yield root
    if not was:
        unregister("vr_tracking")


def _headset_program(tmp_path):
    from hetskills_runtime.program.loader import load_program

    time = np.arange(0.0, 1.0 + 1e-9, 0.1)  # 1 s at 10 Hz: the head walks 0.3 m along +x, above the spawn
    write_csv(tmp_path / "headset.csv", time, poses(time, np.stack([0.3 * time, np.zeros_like(time), np.full_like(time, 1.5)], -1)))
    (tmp_path / "program.yaml").write_text(PROGRAM)
    return load_program(tmp_path / "program.yaml")


def test_a_vr_tracking_unit_plays_a_headset_file_to_its_end_in_the_executor(vr_skills, tmp_path, monkeypatch):
    """Compiled and run as `hetskills exec` does; the relative file resolves against the program's folder."""
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.skills import get

    program = _headset_program(tmp_path)
    monkeypatch.chdir("/")  # not the program's folder
    plan = compile_program(program, skills_root=vr_skills, library_dir=tmp_path / "no_library")
    skill, aimed = get("vr_tracking"), []
    goal = skill.goal

    def recording_goal(state, schedule, t):
        out = goal(state, schedule, t)
        aimed.append((schedule.aimed_clip_time, schedule.aimed_at))
        return out

    monkeypatch.setattr(skill, "goal", recording_goal)
    outcomes = ProgramExecutor(plan, episodes=2, end_on_fall=False, max_unit_seconds=3.0).run()
    assert [(o.ended_by, o.success) for o in outcomes] == [("schedule_complete", True)] * 2
    assert outcomes[0].seconds == pytest.approx(1.0, abs=1e-6)
    clip_time, last = aimed[-1]
    assert clip_time == pytest.approx(1.0)
    torch.testing.assert_close(last.body_pos[:, HEAD], torch.tensor([0.3, 0.0, 1.5]).expand(2, 3), atol=1e-5, rtol=0)


def test_compile_program_accepts_a_vr_tracking_unit_with_a_headset_file(vr_skills, tmp_path):
    from hetskills_runtime.program.compile import compile_program

    compile_program(_headset_program(tmp_path), skills_root=vr_skills, library_dir=tmp_path / "no_library")


def test_compile_program_refuses_a_broken_headset_file_at_its_field(vr_skills, tmp_path):
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.loader import load_program

    (tmp_path / "headset.csv").write_text(",".join(CSV_COLUMNS) + "\n" + ",".join(["0"] * 21) + "\n")  # 21 of 22 values
    (tmp_path / "program.yaml").write_text(PROGRAM)
    with pytest.raises(CompileError) as info:
        compile_program(load_program(tmp_path / "program.yaml"), skills_root=vr_skills, library_dir=tmp_path / "no_library")
    message = str(info.value)
    assert f"{tmp_path / 'program.yaml'}:5:" in message and "units[0].condition.file" in message
    assert f"{tmp_path / 'headset.csv'}" in message
