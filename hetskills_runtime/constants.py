"""Numbers shared by the env, the trainers, the evaluations and the executor: one place each.

The body-part split lives in :mod:`.character.skeleton` (``BODY_PART_SPLITS``) and the
observation sizes in :mod:`.sim.observations` (``PROPRIO_DIM``, ``GOAL_FRAME_DIM``); this
module holds the rest.
"""

FAILURE_DISTANCE = 0.5
"""m: a tracked motion has failed (fallen) once the *mean* body position error against its
reference exceeds this at any frame (the paper's success criterion; evaluations and the executor)."""

TERMINATION_DISTANCE = 0.5
"""m: training ends an episode early once *any* body strays this far from its reference."""

FUTURE_FRAMES = 2
"""Reference frames (1..K control steps ahead) in the tracking goal: the paper's 2-step tracker."""
