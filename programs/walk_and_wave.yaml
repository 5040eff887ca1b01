# Path follow, then text to motion: the humanoid walks from standing through three waypoints (a gentle
# left bend, about 6 m at up to 1.2 m/s), then waves both hands where it stopped. The path-follow unit is
# the stage-4 skill (a gate over the frozen text-to-motion prior's walking prompts and a residual, trained
# with PPO: docs/downstream.md); then 1.5 s of tracking a clip of a person standing still to come to a stop, and
# the wave, a text-to-motion unit; one frozen decoder under all three. Measured: docs/programs.md.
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
  - name: come_to_a_stop  # a settling unit: the tracker follows a clip of a person standing still, blended in from
    # the character's own pose and momentum over 1 s, the clip moved along with the character (reanchor) so that the
    # momentum does not count as losing it; the wave then starts from a standing pose (docs/programs.md)
    skill: tracking
    initialization: {from_previous: true}
    condition: {clip: samp_reach_s2_bathroom1_lights_1_bathroom1_4_s003, start: 0.0, end: 1.5, blend_in: 1.0, reanchor: 0.25}
  - name: wave
    skill: text_to_motion
    initialization: {from_previous: true, memory: keep}
    condition: {prompt: a person waves both hands}
    terminate: {kind: duration, seconds: 3.0}
