# Strike, then text to motion: the humanoid walks up to a target standing 3 m ahead and a little to its left,
# pushes it over with both hands, comes to a stop, then waves both hands. The strike unit is the stage-4 skill
# trained in the push style (a gate over the frozen text-to-motion prior's walking and pushing prompts and a
# residual: docs/downstream.md); a first touch of the target with anything but the hands is a foul and fails the
# unit. Then 1 s of tracking a slow walk backwards (off the fallen target), 1.5 s of tracking a clip of a person
# standing still, and the wave, a text-to-motion unit; one frozen decoder under all four. Measured: docs/programs.md.
name: push_and_wave
description: A humanoid walks up to a target, pushes it over with both hands, comes to a stop, then waves both hands.
scene:
  objects:
    - {kind: strike_target, name: target, position: [3.0, 1.0, 0.0]}
units:
  - name: push_it_over
    skill: strike
    initialization:
      spawn: {position: [0.0, 0.0], heading: 0.0}
    condition: {target: target, style: push}
    on_failure: {retry: 2}
    terminate:
      kind: any
      of:
        - {kind: knocked_down, object: target, angle: 78, frames: 15}
        - {kind: timeout, seconds: 12}
  - name: step_back  # the pushed target lies at the feet: most stops lost after a push stood on it or tripped over it
    skill: tracking
    initialization: {from_previous: true}
    condition: {clip: bn1_walk-back_old_001, start: 0.0, end: 1.0, blend_in: 0.5, reanchor: 0.25}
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
