# Path follow, then text to motion: the humanoid walks from standing through three waypoints (a gentle
# left bend, about 6 m at up to 1.2 m/s), then waves both hands where it stopped. The path-follow unit is
# the stage-4 skill (a gate over the frozen text-to-motion prior's walking prompts and a residual, trained
# with PPO: docs/downstream.md); then 1.5 s of "a person stands still" to come to a stop, and the wave, both
# text-to-motion units; one frozen decoder under all three. Measured: docs/programs.md.
name: walk_and_wave
description: A humanoid walks a gently bending path of three waypoints from standing, comes to a stop, then waves both hands.
units:
  - name: walk_the_path
    skill: path_follow
    initialization:
      spawn: {position: [0.0, 0.0], heading: 0.0}
    condition:
      waypoints: [[2.5, 0.0], [4.5, 0.8], [6.0, 2.0]]
      max_speed: 1.2
    terminate:
      kind: any
      of:
        - {kind: schedule_complete}
        - {kind: timeout, seconds: 20}
  - name: come_to_a_stop  # a settling unit: "waves both hands" straight from the walk fell in 6 of 9 episodes
    skill: text_to_motion
    initialization: {from_previous: true, memory: keep}
    condition: {prompt: a person stands still}
    terminate: {kind: duration, seconds: 1.5}
  - name: wave
    skill: text_to_motion
    initialization: {from_previous: true, memory: keep}
    condition: {prompt: a person waves both hands}
    terminate: {kind: duration, seconds: 3.0}
