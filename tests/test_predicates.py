"""Terminate predicates on small hand-built batches: thresholds at their exact boundaries, the
consecutive-frame counters, failure flags, per-environment independence and the reasons given."""

import math

import pytest
import torch

from hetskills_runtime.character.skeleton import BODY_NAMES, body_index
from hetskills_runtime.program.models import (
    AllOf, AnyOf, Duration, KnockedDown, Lifted, Never, Placed, Reached, RelativeLocation, ScheduleComplete, Timeout,
)
from hetskills_runtime.program.predicates import StepContext, TerminateEvaluator
from hetskills_runtime.sim.scene import Box, Chair, PathMarker, Platform, Scene, StrikeTarget

FAR = (-20.0, -20.0, 0.9)  # where every body sits unless a test moves it

# Dyadic sizes, so that the boundaries below are exact in float32:
# desk top centre (2, 0, 0.75), footprint half extents (0.5, 0.25); box1 rests on it at z = 0.75 + 0.25 = 1.0;
# a hand counts as let go beyond max(box1.size) / 2 + 0.1 = 0.5 m from the box centre.
SCENE = Scene(objects=[
    Box(name="box1", size=(0.8, 0.5, 0.5), position=(1.0, 0.0, 0.25)),
    Platform(name="desk", size=(1.0, 0.5, 0.75), position=(2.0, 0.0, 0.0)),
    StrikeTarget(name="bag", position=(0.0, 2.0, 0.0)),
    Chair(name="chair1", position=(2.0, 0.0, 0.0), yaw=math.pi / 2),
    PathMarker(name="path", points=[(3.0, -1.0), (4.0, -1.0)]),
])
UPRIGHT = (1.0, 0.0, 0.0, 0.0)


def up(x: float) -> float:
    """The next float32 above x."""
    return float(torch.nextafter(torch.tensor(x), torch.tensor(math.inf)))


def down(x: float) -> float:
    """The next float32 below x."""
    return float(torch.nextafter(torch.tensor(x), torch.tensor(-math.inf)))


def tilt(degrees: float, axis=(1.0, 0.0, 0.0)) -> tuple[float, float, float, float]:
    """wxyz quaternion of a rotation by ``degrees`` about ``axis`` (unit)."""
    h = math.radians(degrees) / 2
    return (math.cos(h), *(math.sin(h) * a for a in axis))


def ctx(n: int, *, bodies=None, objects=None, rots=None, start=None, elapsed=0.0, done=False) -> StepContext:
    """A StepContext for ``n`` environments.

    bodies: {body name: [xyz per env]} (others at FAR); objects / rots: {free object: [xyz / wxyz per env]}
    (default: where the scene puts them, upright); start: {object: [xyz per env]} (default: the scene's);
    elapsed / done: a number or one value per env."""
    body_pos = torch.tensor(FAR).repeat(n, len(BODY_NAMES), 1)
    for name, rows in (bodies or {}).items():
        body_pos[:, body_index(name)] = torch.tensor(rows, dtype=torch.float32)
    initial = {o.name: o.position for o in SCENE.objects if o.free}
    object_pos = {k: torch.tensor([p] * n, dtype=torch.float32) for k, p in initial.items()}
    object_rot = {k: torch.tensor([UPRIGHT] * n, dtype=torch.float32) for k in initial}
    start_pos = {k: torch.tensor([p] * n, dtype=torch.float32) for k, p in initial.items()}
    for k, rows in (objects or {}).items():
        object_pos[k] = torch.tensor(rows, dtype=torch.float32)
    for k, rows in (rots or {}).items():
        object_rot[k] = torch.tensor(rows, dtype=torch.float32)
    for k, rows in (start or {}).items():
        start_pos[k] = torch.tensor(rows, dtype=torch.float32)
    elapsed = torch.tensor(elapsed if isinstance(elapsed, (list, tuple)) else [elapsed] * n, dtype=torch.float32)
    done = torch.tensor(done if isinstance(done, (list, tuple)) else [done] * n, dtype=torch.bool)
    return StepContext(body_pos, object_pos, object_rot, elapsed, done, start_pos)


def once(pred, step: StepContext, scene: Scene = SCENE):
    """(ended, failed, reasons) of a fresh evaluator's first step, as Python lists."""
    ended, failed, reasons = TerminateEvaluator(pred, scene, len(step.elapsed)).update(step)
    return ended.tolist(), failed.tolist(), reasons


def run(pred, steps: list[StepContext], scene: Scene = SCENE) -> list[list[bool]]:
    """``ended`` per step of one evaluator fed ``steps`` in order."""
    ev = TerminateEvaluator(pred, scene, len(steps[0].elapsed))
    return [ev.update(s)[0].tolist() for s in steps]


# -- reached -----------------------------------------------------------------------------------


def test_reached_holds_at_exactly_the_radius_and_not_just_beyond():
    pred = Reached(target=[1.0, 2.0], radius=0.5, frames=1)
    # pelvis 0.5 m (exactly), one float32 step more than 0.5 m, 0.25 m and 0.75 m from the target
    pelvis = [[1.5, 2.0, 0.9], [up(1.5), 2.0, 0.9], [1.0, 1.75, 0.9], [1.0, 2.75, 0.9]]
    ended, failed, reasons = once(pred, ctx(4, bodies={"Pelvis": pelvis}))
    assert ended == [True, False, True, False]
    assert failed == [False] * 4
    assert reasons == ["reached"] * 4


def test_reached_measures_horizontal_distance_only():
    pred = Reached(target=[1.0, 0.0, 5.0], radius=0.3, frames=1)  # the target's z is ignored
    pelvis = [[1.0, 0.0, 0.9], [1.0, 0.0, 5.0], [1.0, 0.4, 5.0]]
    assert once(pred, ctx(3, bodies={"Pelvis": pelvis}))[0] == [True, True, False]


def test_reached_measures_the_named_body():
    pred = Reached(target=[1.0, 0.0], radius=0.25, frames=1, body="R_Hand")
    # env 0: the pelvis on the target, the hand away; env 1: the hand on the target, the pelvis away
    step = ctx(2, bodies={"Pelvis": [[1.0, 0.0, 0.9], [0.0, 0.0, 0.9]], "R_Hand": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]})
    assert once(pred, step)[0] == [False, True]
    assert once(Reached(target=[1.0, 0.0], radius=0.25, frames=1), step)[0] == [True, False]  # default body: Pelvis


def test_reached_needs_consecutive_frames_and_restarts_the_count_when_left():
    pred = Reached(target=[0.0, 0.0], radius=0.5, frames=3)
    inside, outside = [0.0, 0.0, 0.9], [2.0, 0.0, 0.9]
    env0 = [inside, inside, inside, inside, inside, inside]
    env1 = [inside, inside, outside, inside, inside, inside]
    steps = [ctx(2, bodies={"Pelvis": [a, b]}) for a, b in zip(env0, env1)]
    assert run(pred, steps) == [
        [False, False], [False, False], [True, False], [True, False], [True, False], [True, True],
    ]


def test_reached_an_object_follows_where_a_free_object_is_now():
    pred = Reached(target="box1", radius=0.25, frames=1)
    # the box was moved from (1, 0) to (3, 1) in env 0 only; both pelvises stand at (3, 1)
    step = ctx(2, bodies={"Pelvis": [[3.0, 1.0, 0.9]] * 2}, objects={"box1": [[3.0, 1.0, 0.25], [1.0, 0.0, 0.25]]})
    assert once(pred, step)[0] == [True, False]


def test_reached_a_static_object_a_path_and_a_point_in_an_objects_frame():
    # chair1 stands at (2, 0) turned a quarter turn: its forward (+x local) is world +y
    front = RelativeLocation(object="chair1", offset=(0.5, 0.0))
    pelvis = [[2.0, 0.5, 0.9], [2.5, 0.0, 0.9]]  # 0.5 m in front of it; 0.5 m along world +x (its right side)
    assert once(Reached(target=front, radius=0.1, frames=1), ctx(2, bodies={"Pelvis": pelvis}))[0] == [True, False]
    assert once(Reached(target="chair1", radius=0.1, frames=1), ctx(1, bodies={"Pelvis": [[2.0, 0.0, 0.9]]}))[0] == [True]
    # a path marker's position is its first waypoint
    pelvis = [[3.0, -1.0, 0.9], [4.0, -1.0, 0.9]]
    assert once(Reached(target="path", radius=0.1, frames=1), ctx(2, bodies={"Pelvis": pelvis}))[0] == [True, False]


# -- lifted ------------------------------------------------------------------------------------


def test_lifted_holds_at_exactly_the_height_above_the_start_and_not_just_below():
    pred = Lifted(object="box1", height=0.5, frames=1)
    ended, failed, reasons = once(pred, ctx(2, objects={"box1": [[1.0, 0.0, 0.75], [1.0, 0.0, down(0.75)]]}))
    assert ended == [True, False]
    assert failed == [False, False]
    assert reasons == ["lifted", "lifted"]


def test_lifted_is_measured_from_each_environments_start_height():
    pred = Lifted(object="box1", height=0.5, frames=1)
    # both boxes at z = 1.25 now; env 0 started on the floor (0.25), env 1 on a shelf (1.0)
    step = ctx(2, objects={"box1": [[1.0, 0.0, 1.25]] * 2}, start={"box1": [[1.0, 0.0, 0.25], [1.0, 0.0, 1.0]]})
    assert once(pred, step)[0] == [True, False]


def test_lifted_needs_consecutive_frames_and_a_drop_restarts_the_count():
    pred = Lifted(object="box1", height=0.25, frames=2)
    high, low = [1.0, 0.0, 0.75], [1.0, 0.0, 0.3]
    heights = [(high, high), (high, low), (high, high), (low, high)]
    steps = [ctx(2, objects={"box1": [a, b]}) for a, b in heights]
    assert run(pred, steps) == [[False, False], [True, False], [True, False], [False, True]]


def test_lifted_counts_the_lowest_corner_of_a_turned_box():
    scene = Scene(objects=[Box(name="crate", size=(0.4, 0.3, 0.3), position=(0.0, 0.0, 0.15))])
    turned = tilt(90.0, axis=(0.0, 1.0, 0.0))  # the 0.4 m side now vertical: lowest corner 0.2 m below the centre
    n = 2
    step = StepContext(
        torch.tensor(FAR).repeat(n, len(BODY_NAMES), 1),
        {"crate": torch.tensor([[0.0, 0.0, 0.46]] * n)},  # centre 0.31 m above its start
        {"crate": torch.tensor([turned, UPRIGHT])},
        torch.zeros(n), torch.zeros(n, dtype=torch.bool),
        {"crate": torch.tensor([[0.0, 0.0, 0.15]] * n)},
    )
    # env 0: lowest corner at 0.26 m, only 0.26 m above where it rested (0 m): not lifted 0.3 m; env 1: flat, 0.31 m up
    assert once(Lifted(object="crate", height=0.3, frames=1), step, scene)[0] == [False, True]


def test_lifted_uses_the_rotation_at_the_unit_start_when_given():
    # box1 (0.8 x 0.5 x 0.5) started on its end: centre 0.4 m up, lowest corner on the floor
    on_end = tilt(90.0, axis=(0.0, 1.0, 0.0))
    step = ctx(3, objects={"box1": [[1.0, 0.0, 0.9], [1.0, 0.0, 0.75], [1.0, 0.0, 0.9]]},
               rots={"box1": [on_end, UPRIGHT, UPRIGHT]}, start={"box1": [[1.0, 0.0, 0.4]] * 3})
    step.start_object_rot = {"box1": torch.tensor([on_end] * 3)}
    # env 0: still on its end, lowest corner 0.5 m up; env 1: laid flat, lowest corner 0.5 m up (centre only 0.35 m);
    # env 2: laid flat with the centre 0.5 m up, lowest corner 0.65 m up
    pred = Lifted(object="box1", height=0.45, frames=1)
    assert once(pred, step)[0] == [True, True, True]
    assert once(Lifted(object="box1", height=0.6, frames=1), step)[0] == [False, False, True]


# -- placed ------------------------------------------------------------------------------------


def test_placed_requires_the_box_centre_over_the_top_edges_included():
    pred = Placed(object="box1", on="desk", frames=1, released=False)
    centres = [
        [2.5, 0.0, 1.0], [up(2.5), 0.0, 1.0],  # at the +x edge of the top; just past it
        [2.0, -0.25, 1.0], [2.0, down(-0.25), 1.0],  # at the -y edge; just past it
        [1.5, 0.25, 1.0],  # a corner
    ]
    ended, failed, reasons = once(pred, ctx(5, objects={"box1": centres}))
    assert ended == [True, False, True, False, True]
    assert failed == [False] * 5
    assert reasons == ["placed"] * 5


def test_placed_requires_the_box_to_rest_on_the_top_within_5_cm():
    pred = Placed(object="box1", on="desk", frames=1, released=False)
    # resting height of the centre: desk top 0.75 + half the box's 0.5 m height = 1.0
    zs = [1.0, 1.049, 1.051, 0.951, 0.949, 0.25]
    ended = once(pred, ctx(len(zs), objects={"box1": [[2.0, 0.0, z] for z in zs]}))[0]
    assert ended == [True, True, False, True, False, False]  # the last: on the floor under the desk's footprint


def test_placed_with_released_requires_both_hands_more_than_the_clearance_away():
    pred = Placed(object="box1", on="desk", frames=1)  # released: True by default
    box = [[2.0, 0.0, 1.0]] * 4
    # clearance: max(box size) / 2 + 0.1 = 0.5 m from the box centre, strictly more
    left = [[2.0, 0.0, 1.5], [2.0, 0.0, up(1.5)], [2.0, 0.0, up(1.5)], [2.0, 0.0, 1.2]]
    right = [[2.0, 3.0, 1.0], [2.0, 3.0, 1.0], [2.0, 0.4, 1.0], [2.0, 3.0, 1.0]]
    step = ctx(4, objects={"box1": box}, bodies={"L_Hand": left, "R_Hand": right})
    assert once(pred, step)[0] == [False, True, False, False]
    # the same hands do not matter without released
    assert once(Placed(object="box1", on="desk", frames=1, released=False), step)[0] == [True] * 4


def test_placed_needs_consecutive_frames():
    pred = Placed(object="box1", on="desk", frames=3, released=False)
    on, held = [2.0, 0.0, 1.0], [2.0, 0.0, 1.2]
    frames = [(on, on), (on, held), (on, on), (held, on), (on, on)]
    steps = [ctx(2, objects={"box1": [a, b]}) for a, b in frames]
    assert run(pred, steps) == [[False, False], [False, False], [True, False], [False, False], [False, True]]


def test_placed_on_a_turned_platform_uses_its_footprint():
    # a 2 m x 0.5 m shelf turned a quarter turn: it covers |x| <= 0.25, |y| <= 1 of the world
    scene = Scene(objects=[
        Box(name="box1", size=(0.8, 0.5, 0.5), position=(1.0, 0.0, 0.25)),
        Platform(name="shelf", size=(2.0, 0.5, 0.75), position=(0.0, 0.0, 0.0), yaw=math.pi / 2),
    ])
    centres = [[0.0, 0.8, 1.0], [0.8, 0.0, 1.0]]  # on the shelf; beside it, over the floor
    assert once(Placed(object="box1", on="shelf", frames=1, released=False), ctx(2, objects={"box1": centres}), scene)[0] == [True, False]
    # its edges, turned with it: a corner of the footprint (x = 0.25, y = 1) is on it; just past x = 0.25, or y = 1, is not
    centres = [[0.25, 1.0, 1.0], [up(0.25), 0.0, 1.0], [0.0, up(1.0), 1.0]]
    assert once(Placed(object="box1", on="shelf", frames=1, released=False), ctx(3, objects={"box1": centres}), scene)[0] == [True, False, False]


def test_placed_a_box_lying_on_its_side_rests_by_its_lowest_corner():
    pred = Placed(object="box1", on="desk", frames=1, released=False)
    on_side = tilt(90.0, axis=(0.0, 1.0, 0.0))  # box1's 0.8 m side vertical: its centre rests 0.4 m above the top
    on_edge = tilt(45.0)  # balanced on an edge: the lowest edge 0.25 * sqrt(2) below the centre
    edge_z = 0.75 + 0.25 * math.sqrt(2.0)
    rots = [on_side, on_side, on_side, UPRIGHT, on_edge, on_edge]
    zs = [1.15, 1.19, 1.0, 1.15, edge_z, 1.0]
    ended = once(pred, ctx(len(zs), objects={"box1": [[2.0, 0.0, z] for z in zs]}, rots={"box1": rots}))[0]
    # on its side at 1.15 (and within 5 cm); on its side at the upright height is sunk 15 cm into the top;
    # upright at 1.15 is 15 cm above it; on its edge at edge_z rests, at 1.0 it does not
    assert ended == [True, True, False, False, True, False]


# -- knocked_down -------------------------------------------------------------------------------


def test_knocked_down_holds_from_the_angle_on():
    pred = KnockedDown(object="bag", frames=1)  # 78 degrees by default
    rots = [tilt(77.99), tilt(78.01), tilt(78.01, axis=(0.0, 1.0, 0.0)), tilt(90.0), UPRIGHT]
    ended, failed, reasons = once(pred, ctx(5, rots={"bag": rots}))
    assert ended == [False, True, True, True, False]
    assert failed == [False] * 5
    assert reasons == ["knocked_down"] * 5
    assert once(KnockedDown(object="bag", angle=30.0, frames=1), ctx(2, rots={"bag": [tilt(29.99), tilt(30.01)]}))[0] == [False, True]


def test_knocked_down_ignores_spin_about_the_vertical():
    pred = KnockedDown(object="bag", angle=78.0, frames=1)
    spun = tilt(180.0, axis=(0.0, 0.0, 1.0))  # turned round, still upright
    upside_down = tilt(180.0)
    spun_and_tilted = _mul(spun, tilt(80.0))  # tilted 80 degrees, then turned round
    assert once(pred, ctx(3, rots={"bag": [spun, upside_down, spun_and_tilted]}))[0] == [False, True, True]


def _mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def test_knocked_down_must_stay_down_for_its_frames():
    pred = KnockedDown(object="bag", angle=78.0, frames=2)
    fallen, rocking = tilt(85.0), tilt(60.0)
    rots = [(fallen, fallen), (fallen, rocking), (fallen, fallen), (rocking, fallen)]
    steps = [ctx(2, rots={"bag": [a, b]}) for a, b in rots]
    assert run(pred, steps) == [[False, False], [True, False], [True, False], [False, True]]


# -- schedule_complete, timeout, duration, never ---------------------------------------------------


def test_schedule_complete_follows_each_environments_schedule():
    ended, failed, reasons = once(ScheduleComplete(), ctx(3, done=[True, False, True]))
    assert ended == [True, False, True]
    assert failed == [False] * 3
    assert reasons == ["schedule_complete"] * 3


def test_timeout_ends_as_a_failure_and_duration_as_a_success():
    elapsed = [0.3, 0.2999995, 0.299998, 0.1]  # the limit, within its 1e-6 s tolerance, before it, well before
    ended, failed, reasons = once(Timeout(seconds=0.3), ctx(4, elapsed=elapsed))
    assert ended == [True, True, False, False]
    assert failed == [True, True, False, False]
    assert reasons == ["timeout"] * 4
    ended, failed, reasons = once(Duration(seconds=0.3), ctx(4, elapsed=elapsed))
    assert ended == [True, True, False, False]
    assert failed == [False] * 4
    assert reasons == ["duration"] * 4


def test_duration_ends_on_the_control_step_that_reaches_it():
    """Elapsed time is a running sum of 1/30 s steps (as the executor keeps it): 0.3 s ends on step 9, not 10."""
    ev = TerminateEvaluator(Duration(seconds=0.3), SCENE, 1)
    elapsed, ends = 0.0, []
    for _ in range(12):
        elapsed += 1 / 30
        ends.append(bool(ev.update(ctx(1, elapsed=elapsed))[0][0]))
    assert ends.index(True) == 8 and all(ends[8:])


def test_never_never_ends():
    ended, failed, reasons = once(Never(), ctx(2, elapsed=1e5, done=True))
    assert ended == [False, False] and failed == [False, False] and reasons == ["never", "never"]


# -- any / all -------------------------------------------------------------------------------------


def test_any_of_ends_per_environment_named_by_the_predicate_that_holds():
    pred = AnyOf(of=[Reached(target=[0.0, 0.0], radius=0.5, frames=1), Timeout(seconds=10.0)])
    pelvis = [[0.0, 0.0, 0.9], [5.0, 0.0, 0.9], [5.0, 0.0, 0.9]]
    ended, failed, reasons = once(pred, ctx(3, bodies={"Pelvis": pelvis}, elapsed=[1.0, 10.0, 1.0]))
    assert ended == [True, True, False]
    assert failed == [False, True, False]
    assert reasons[:2] == ["reached", "timeout"]


def test_any_of_names_the_first_listed_predicate_when_several_hold():
    pred = AnyOf(of=[Timeout(seconds=1.0), Reached(target=[0.0, 0.0], radius=0.5, frames=1)])
    ended, failed, reasons = once(pred, ctx(1, bodies={"Pelvis": [[0.0, 0.0, 0.9]]}, elapsed=2.0))
    assert (ended, failed, reasons) == ([True], [True], ["timeout"])


def test_any_of_failure_agrees_with_the_predicate_that_names_the_end():
    pred = AnyOf(of=[Reached(target=[0.0, 0.0], radius=0.5, frames=1), Timeout(seconds=1.0)])
    ended, failed, reasons = once(pred, ctx(1, bodies={"Pelvis": [[0.0, 0.0, 0.9]]}, elapsed=1.0))
    assert ended == [True]
    assert failed[0] == (reasons[0] == "timeout"), (failed, reasons)
    assert (failed, reasons) == ([False], ["reached"])


def test_any_of_failure_follows_the_first_member_that_holds_per_environment():
    pred = AnyOf(of=[Reached(target=[0.0, 0.0], radius=0.5, frames=1), Timeout(seconds=1.0), Duration(seconds=0.5)])
    pelvis = [[0.0, 0.0, 0.9], [5.0, 0.0, 0.9], [5.0, 0.0, 0.9], [5.0, 0.0, 0.9]]
    ended, failed, reasons = once(pred, ctx(4, bodies={"Pelvis": pelvis}, elapsed=[2.0, 2.0, 0.7, 0.1]))
    assert ended == [True, True, True, False]
    assert failed == [False, True, False, False]
    assert reasons == ["reached", "timeout", "duration", ""]


def test_nested_any_and_all_report_failure_only_when_they_end():
    pred = AnyOf(of=[AllOf(of=[Timeout(seconds=1.0), ScheduleComplete()]), Duration(seconds=0.5)])
    # env 0: the inner all ends (a failure) and is listed first; env 1: only its timeout holds, the duration ends
    # the unit as a success; env 2: nothing has ended
    ended, failed, reasons = once(pred, ctx(3, elapsed=[1.0, 1.0, 0.1], done=[True, False, False]))
    assert ended == [True, True, False]
    assert failed == [True, False, False]
    assert reasons == ["all(timeout, schedule_complete)", "duration", ""]


def test_any_of_keeps_counting_the_frames_of_every_member():
    pred = AnyOf(of=[Lifted(object="box1", height=0.25, frames=3), Reached(target=[0.0, 0.0], radius=0.5, frames=1)])
    steps = []
    for k in range(3):
        pelvis = [[5.0, 0.0, 0.9], [0.0, 0.0, 0.9] if k == 1 else [5.0, 0.0, 0.9]]
        steps.append(ctx(2, bodies={"Pelvis": pelvis}, objects={"box1": [[1.0, 0.0, 0.75]] * 2}))
    assert run(pred, steps) == [[False, False], [False, True], [True, True]]


def test_all_of_needs_every_member_at_once_and_names_them():
    pred = AllOf(of=[Reached(target=[2.0, 0.0], radius=0.5, frames=1), Lifted(object="box1", height=0.25, frames=1)])
    pelvis = [[2.0, 0.0, 0.9], [2.0, 0.0, 0.9], [0.0, 0.0, 0.9]]
    boxes = [[2.0, 0.0, 0.75], [2.0, 0.0, 0.25], [2.0, 0.0, 0.75]]
    ended, failed, reasons = once(pred, ctx(3, bodies={"Pelvis": pelvis}, objects={"box1": boxes}))
    assert ended == [True, False, False]
    assert failed[0] is False
    assert reasons == ["all(reached, lifted)"] * 3


def test_all_of_with_a_timeout_ends_as_a_failure():
    pred = AllOf(of=[Timeout(seconds=1.0), ScheduleComplete()])
    ended, failed, _ = once(pred, ctx(3, elapsed=[1.0, 1.0, 0.5], done=[True, False, True]))
    assert ended == [True, False, False]
    assert failed == [True, False, False]  # env 1: the timeout holds but all has not ended: no failure yet


def test_operators_build_flat_any_and_all():
    a, b, c = Timeout(seconds=1.0), ScheduleComplete(), Never()
    either = a | b | c
    both = a & b & c
    assert isinstance(either, AnyOf) and [p.kind for p in either.of] == ["timeout", "schedule_complete", "never"]
    assert isinstance(both, AllOf) and [p.kind for p in both.of] == ["timeout", "schedule_complete", "never"]
    assert once(either, ctx(2, elapsed=[0.0, 0.0], done=[True, False])) == ([True, False], [False, False], ["schedule_complete", ""])


def test_an_unknown_predicate_is_refused():
    with pytest.raises(TypeError, match="unsupported terminate predicate str"):
        once("reached", ctx(1))


# -- schedule_complete in the executor ---------------------------------------------------------------

SCHEDULED = """\
name: fast
units:
  - skill: tracking
    condition: {clip: still, start: 0.1, end: 0.3, speed: 2.0}
    terminate: {kind: schedule_complete}
"""


def test_schedule_complete_ends_when_the_played_range_reaches_its_end(tmp_path):
    """0.1 s to 0.3 s of the clip at 2x: 0.1 s, three 1/30 s control steps, not four."""
    try:
        from program_fixtures import export_untrained_tracking, write_standing_library
    except ImportError as e:  # the skill registry (checkpoint export) does not import in this tree
        pytest.skip(f"cannot build a tracking skill here: {e}")

    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program

    write_standing_library(tmp_path / "lib", ["still"], frames=16)
    skills = export_untrained_tracking(tmp_path / "skills")
    (tmp_path / "p.yaml").write_text(SCHEDULED)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=skills, library_dir=tmp_path / "lib")
    out = ProgramExecutor(plan, episodes=2, max_unit_seconds=1.0, end_on_fall=False).run()
    assert [(o.ended_by, o.success) for o in out] == [("schedule_complete", True)] * 2
    assert [o.seconds for o in out] == [pytest.approx(3 / 30, abs=1e-6)] * 2
