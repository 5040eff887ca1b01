"""Program recordings as MCAP (hetskills_runtime.record.mcap_recorder / replay) and `hetskills render`."""

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import imageio.v2 as imageio
import jsonschema
import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from typer.testing import CliRunner

from hetskills_runtime.character.skeleton import BODY_NAMES, smpl_skeleton
from hetskills_runtime.record.mcap_recorder import CHANNELS, McapRecorder, humanoid_primitives
from hetskills_runtime.record.replay import read_recording, render_recording
from hetskills_runtime.sim.scene import Box, Scene, StrikeTarget

REPO = Path(__file__).resolve().parents[1]
FRAMES = 5
DT = 1.0 / 30.0
EXPECTED_SCHEMAS = {
    "/scene": "foxglove.SceneUpdate",
    "/humanoid/qpos": "hetskills.HumanoidQpos",
    "/units": "hetskills.UnitEvent",
    "/log": "foxglove.Log",
    "/latents": "hetskills.LatentNorms",
    "/routing": "hetskills.RoutingWeights",
}


def _scene() -> Scene:
    return Scene(objects=[Box(name="box1", position=(1.0, 0.0, 0.15)), StrikeTarget(name="target", position=(0.0, 2.0, 0.0))])


def _pose(num_envs: int, i: int):
    """Rest-pose humanoids moving along +x (env e offset by e metres in y); qpos and free objects to match."""
    rest = smpl_skeleton().rest_positions()
    root = np.array([0.05 * i, 0.0, 0.95])
    body_pos = np.stack([root + rest - rest[0] + np.array([0.0, e, 0.0]) for e in range(num_envs)])
    body_rot = np.zeros((num_envs, 24, 4))
    body_rot[..., 0] = 1.0
    qpos = np.zeros((num_envs, 76))
    qpos[:, :3] = body_pos[:, 0]
    qpos[:, 3] = 1.0
    qpos[:, 10] = 0.01 * i  # a hinge, so frames differ
    obj_pos = np.array([[[1.0 + 0.1 * i, e, 0.15], [0.0, 2.0 + e, 0.0]] for e in range(num_envs)])
    obj_rot = np.zeros((num_envs, 2, 4))
    obj_rot[..., 0] = 1.0
    return body_pos, body_rot, qpos, obj_pos, obj_rot


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    with McapRecorder(path, scene=_scene(), num_envs=2) as rec:
        rec.unit_event(0, "walk_to_box", "locomotion", "start", time_s=0.0)
        for i in range(FRAMES):
            bp, br, q, op, orot = _pose(2, i)
            if i % 2:  # torch tensors are accepted as well as numpy arrays
                bp, br, q, op, orot = (torch.from_numpy(a).float() if a is not q else torch.from_numpy(a) for a in (bp, br, q, op, orot))
            rec.frame(i * DT, bp, br, q, op, orot)
            rec.latents(i * DT, {"arm": torch.tensor([3.0, 4.0]), "body": 0.5})
            if i == 2:
                rec.unit_event(0, "walk_to_box", "locomotion", "end", reason="reached", success=True)
                rec.unit_event(1, "strike", "strike", "start")
                rec.routing(i * DT, {"locomotion": 0.25, "strike": 0.75})
        rec.routing(None, {"locomotion": 0.0, "strike": 1.0})
        rec.unit_event(1, "strike", "strike", "end", reason="timeout", success=False)
    assert not path.with_name("run.mcap.partial").exists()
    return path


def _summary(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        first_scene = next(json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/scene"]))
    return summary, first_scene


def test_channels_schemas_and_counts(recording):
    summary, _ = _summary(recording)
    channels = {c.topic: c for c in summary.channels.values()}
    assert {t: summary.schemas[c.schema_id].name for t, c in channels.items()} == EXPECTED_SCHEMAS
    for topic, channel in channels.items():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        assert json.loads(schema.data)["title"] == EXPECTED_SCHEMAS[topic]
    counts = {channels_by_id.topic: summary.statistics.channel_message_counts[cid]
              for cid, channels_by_id in summary.channels.items()}
    assert counts == {"/scene": FRAMES, "/humanoid/qpos": 2 * FRAMES, "/units": 4, "/log": 4, "/latents": FRAMES, "/routing": 2}
    rec = read_recording(recording)
    assert rec.message_counts == counts
    assert rec.status == "complete" and rec.num_envs == 2
    assert rec.start_time == 0.0 and rec.end_time == pytest.approx((FRAMES - 1) * DT)


def test_scene_entities(recording):
    _, update = _summary(recording)
    jsonschema.validate(update, CHANNELS["/scene"])
    entities = {e["id"]: e for e in update["entities"]}
    assert set(entities) == {"humanoid/0", "humanoid/1", "object/box1/0", "object/box1/1", "object/target/0", "object/target/1"}
    assert all(e["frame_id"] == "world" and e["timestamp"] == {"sec": 0, "nsec": 0} for e in entities.values())
    human = entities["humanoid/1"]
    prims = humanoid_primitives()
    assert len(human["cubes"]) == 6 and len(human["cylinders"]) == prims.kind.count("cylinder") > 10
    assert len(human["spheres"]) == prims.kind.count("sphere") == 2 * len(human["cylinders"]) + 1  # capsule ends + head
    assert all(c["top_scale"] == 1.0 and c["bottom_scale"] == 1.0 for c in human["cylinders"])
    # every primitive lies near its body: within 0.3 m of some body of env 1 (offset 1 m in y)
    bp = _pose(2, 0)[0][1]
    for prim in human["cubes"] + human["spheres"] + human["cylinders"]:
        p = np.array([prim["pose"]["position"][k] for k in "xyz"])
        assert np.linalg.norm(bp - p, axis=1).min() < 0.3
    head = bp[BODY_NAMES.index("Head")]
    assert human["texts"][0]["text"] == "env 1: walk_to_box (locomotion)"
    assert human["texts"][0]["pose"]["position"]["z"] == pytest.approx(head[2] + 0.35, abs=1e-4)
    box = entities["object/box1/1"]["cubes"][0]
    assert [box["pose"]["position"][k] for k in "xyz"] == pytest.approx([1.0, 1.0, 0.15])
    assert [box["size"][k] for k in "xyz"] == pytest.approx([0.4, 0.3, 0.3])
    target = entities["object/target/0"]["cylinders"][0]
    assert [target["pose"]["position"][k] for k in "xyz"] == pytest.approx([0.0, 2.0, 0.8])
    assert [target["size"][k] for k in "xyz"] == pytest.approx([0.3, 0.3, 1.6])


def test_units_logs_latents_and_qpos(recording):
    rec = read_recording(recording)
    events = [(u["index"], u["event"], u["reason"], u["success"]) for u in rec.unit_events]
    assert events == [(0, "start", "", None), (0, "end", "reached", True), (1, "start", "", None), (1, "end", "timeout", False)]
    assert [u["time"] for u in rec.unit_events] == pytest.approx([0.0, 2 * DT, 2 * DT, (FRAMES - 1) * DT])
    assert [log["level"] for log in rec.logs] == [2, 2, 2, 3]  # INFO, and WARNING for the failed unit
    assert "timeout" in rec.logs[-1]["message"] and "failure" in rec.logs[-1]["message"]
    jsonschema.validate(rec.logs[0], CHANNELS["/log"])
    assert rec.latents[0]["norms"] == {"arm": pytest.approx(5.0), "body": 0.5}
    assert [r["weights"]["strike"] for r in rec.routing] == [0.75, 1.0]
    assert rec.envs == [0, 1]
    track = rec.qpos[1]
    assert track.num_frames == FRAMES and track.fps == pytest.approx(30.0)
    np.testing.assert_array_equal(track.qpos, np.stack([_pose(2, i)[2][1] for i in range(FRAMES)]))
    np.testing.assert_allclose(track.object_qpos["box1"][:, :3], [[1.0 + 0.1 * i, 1.0, 0.15] for i in range(FRAMES)], atol=1e-6)
    assert rec.scene().names == ["box1", "target"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_finalized_after_exception_in_with_block(tmp_path, error):
    path = tmp_path / "interrupted.mcap"
    with pytest.raises(type(error)):
        with McapRecorder(path) as rec:
            bp, br, q, _, _ = _pose(1, 0)
            rec.frame(0.0, bp, br, q)
            rec.unit_event(0, "walk", "locomotion", "start")
            raise error
    assert path.is_file() and not rec.partial_path.exists()
    out = read_recording(path)
    assert out.message_counts["/scene"] == 1 and out.unit_events[0]["name"] == "walk"
    status = out.metadata["hetskills.status"]
    if isinstance(error, KeyboardInterrupt):
        assert out.status == "interrupted" and status["detail"] == "KeyboardInterrupt"
    else:
        assert out.status == "error" and status["detail"] == "RuntimeError: boom"


CHILD = textwrap.dedent("""
    import signal
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal; background jobs inherit SIG_IGN
    import sys
    import numpy as np
    from hetskills_runtime.record.mcap_recorder import McapRecorder

    path, mode = sys.argv[1], sys.argv[2]
    body_pos, body_rot = np.zeros((24, 3)), np.tile([1.0, 0, 0, 0], (24, 1))
    qpos = np.zeros(76); qpos[3] = 1.0

    def loop(rec):
        i = 0
        while True:  # as fast as possible, so the signal usually lands inside a write
            rec.frame(i * 0.01, body_pos, body_rot, qpos)
            i += 1
            if i == 3:
                print("ready", flush=True)

    rec = McapRecorder(path)
    if mode == "with":
        with rec:
            loop(rec)
    else:
        loop(rec)  # never closed: finalized at interpreter exit
""")


@pytest.mark.parametrize(("sig", "mode", "status", "codes"), [
    # Ctrl-C: KeyboardInterrupt through the with-block (Python then exits by SIGINT itself: -2)
    (signal.SIGINT, "with", "interrupted", {1, -signal.SIGINT}),
    # kill: SystemExit(143) with no with-block, then the exit finalizer
    (signal.SIGTERM, "bare", "closed at exit", {143}),
])
def test_finalized_after_real_signal(tmp_path, sig, mode, status, codes):
    path = tmp_path / "signalled.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), mode], cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready", child.stderr.read()
        child.send_signal(sig)
        _, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode in codes, err
    assert path.is_file() and not path.with_name(path.name + ".partial").exists()
    rec = read_recording(path)
    assert rec.status == status
    assert rec.message_counts["/scene"] >= 3 and rec.qpos[0].num_frames == rec.message_counts["/scene"]


def test_close_is_idempotent_and_inputs_are_checked(tmp_path):
    rec = McapRecorder(tmp_path / "a.mcap", num_envs=2)
    bp, br, q, _, _ = _pose(2, 0)
    with pytest.raises(ValueError, match="body_pos"):
        rec.frame(0.0, bp[:, :5], br, q)
    with pytest.raises(ValueError, match="env_ids"):
        rec.frame(0.0, bp, br, q, env_ids=[3])
    rec.frame(0.0, bp[1:], br[1:], q[1:], env_ids=[1])  # rows are env_ids when not all envs are given
    with pytest.raises(ValueError, match="event"):
        rec.unit_event(0, "a", "b", "begin")
    assert rec.close() == rec.close() == tmp_path / "a.mcap"
    with pytest.raises(ValueError, match="closed"):
        rec.frame(0.1, bp, br, q)
    out = read_recording(tmp_path / "a.mcap")
    assert out.envs == [1] and out.message_counts["/scene"] == 1


def test_truncated_file_is_read_up_to_the_cut(recording, tmp_path):
    data = recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 3])
    rec = read_recording(cut)
    assert rec.status == "truncated"
    assert rec.message_counts.get("/scene", 0) <= FRAMES


def test_render_recording_and_cli(recording, tmp_path):
    out = render_recording(recording, tmp_path / "env1.mp4", env=1, width=160, height=120)
    with imageio.get_reader(out, format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == FRAMES and frames[0].shape == (120, 160, 3)
    assert frames[0].std() > 5  # not blank

    from hetskills_runtime.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["render", str(recording), "--out", str(tmp_path / "cli.mp4"), "--env", "0",
                                 "--width", "160", "--height", "120", "--no-scene"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cli.mp4").is_file() and f"{FRAMES} frames of env 0" in " ".join(result.output.split())
    bad = runner.invoke(app, ["render", str(recording), "--out", str(tmp_path / "x.mp4"), "--env", "5"])
    assert bad.exit_code == 2 and "env 5" in " ".join(bad.output.split())


@pytest.fixture
def interactive_sigint():
    """SIGINT raises KeyboardInterrupt, as in a terminal (a background job inherits SIG_IGN)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_signal_during_a_write_is_delivered_after_it(tmp_path, interactive_sigint):
    before = signal.getsignal(signal.SIGINT)
    rec = McapRecorder(tmp_path / "deferred.mcap")
    state = rec._state
    assert signal.getsignal(signal.SIGINT) == state._on_signal
    bp, br, q, _, _ = _pose(1, 0)
    with pytest.raises(KeyboardInterrupt):
        with state.critical():  # as if Ctrl-C arrived in the middle of writing a record
            state._on_signal(signal.SIGINT, None)
            assert state.pending == [signal.SIGINT]
            rec.frame(0.0, bp, br, q)  # the write still completes
    rec.close()
    assert signal.getsignal(signal.SIGINT) == before  # handler restored on close
    assert read_recording(tmp_path / "deferred.mcap").message_counts["/scene"] == 1


def test_humanoid_primitives_follow_mujoco_geoms():
    """Posed from body frames, the primitives sit where MuJoCo puts the geoms (random pose)."""
    import mujoco

    from hetskills_runtime.character.mjcf import build_model

    model = build_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    data.qpos[:3] = [0.3, -0.2, 1.0]
    data.qpos[3:7] = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    data.qpos[7:] = rng.uniform(-0.6, 0.6, model.nq - 7)
    mujoco.mj_kinematics(model, data)
    prims = humanoid_primitives()
    pos, _ = prims.posed(data.xpos[1:], data.xquat[1:])  # body ids are BODY_NAMES index + 1
    row = 0
    for g in range(1, model.ngeom):  # geom 0 is the floor
        np.testing.assert_allclose(pos[row], data.geom_xpos[g], atol=1e-9)
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:  # then the two end spheres
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            np.testing.assert_allclose(pos[row + 1], data.geom_xpos[g] + axis, atol=1e-9)
            row += 3
        else:
            row += 1
    assert row == len(prims.kind)


def test_the_fast_scene_encoding_writes_what_json_dumps_writes():
    """/scene's pre-formatted primitives (Primitives.to_foxglove_json) are byte for byte json.dumps of to_foxglove's
    dicts, for the humanoid and the scene objects, with and without an override colour, for poses whose text has
    exponents (1e-05), large values and -0.0; the written-out cross product is np.cross's, bit for bit."""
    from hetskills_runtime.record.foxglove_scene import _cross, object_shape

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    assert np.array_equal(_cross(a, b), np.cross(a, b))
    shapes = [humanoid_primitives()] + [object_shape(o).prims for o in _scene().objects]
    for prims in shapes:
        n = len(prims.kind)
        for scale in (1.0, 3e-5, 4e4):
            pos = rng.normal(size=(n, 3)) * scale
            pos[0, 0] = -1e-7  # rounds to -0.0
            quat = rng.normal(size=(n, 4))
            quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
            for rgba in (None, (0.1, 0.2, 0.3, 1.0)):
                expected = json.dumps(prims.to_foxglove(pos, quat, rgba), separators=(",", ":"))[1:-1]
                assert prims.to_foxglove_json(pos, quat, rgba) == expected
    pos[0, 1] = np.nan
    with pytest.raises(ValueError, match="JSON"):
        prims.to_foxglove_json(pos, quat)
