# Ours: the paper's prompt B (sit_strike_celebrate.yaml) with the strike a push, the style the shipped
# strike skill was trained for (no kick clip of 2-9 s for its prior). Walk a
# straight path to the front of a chair, sit down / hold / stand up, strike a target
# down, then celebrate with a text-conditioned jumping motion until stopped.
name: sit_push_celebrate
description: >-
  A humanoid walks to a chair, sits down and stands up, moves toward a target object and
  strikes it down, and then celebrates with an open-ended text-conditioned jumping motion.
scene:
  objects:
    # yaw pi: a sitter faces -x, toward the origin where the humanoid starts.
    - {kind: chair, name: chair, position: [3.0, 0.0, 0.0], yaw: 3.14159}
    - {kind: strike_target, name: target, position: [0.5, -2.5, 0.0]}
units:
  - name: walk_to_chair
    skill: path_follow
    initialization:
      spawn: {position: [0.0, 0.0], heading: 0.0}   # the scene origin
    condition:
      target: {object: chair, offset: [0.8, 0.0]}   # in front of the chair
      shape: straight
      max_speed: 1.2
    terminate:
      kind: any
      of:
        - {kind: reached, target: {object: chair, offset: [0.8, 0.0]}, radius: 0.3, frames: 5}
        - {kind: timeout, seconds: 30}
  - name: sit_on_chair
    skill: scene_interaction
    condition:
      object: chair
      # Sit down, hold the seated pose, stand back up; a duration for each target frame.
      schedule:
        - {pose: turn, duration: 1.5}
        - {pose: sit, duration: 2.0}
        - {pose: sit, duration: 2.0}
        - {pose: stand, duration: 2.0}
    terminate: {kind: schedule_complete}
  - name: strike_target
    skill: strike
    # Move toward the target and knock it down with a push of both hands.
    condition: {target: target, style: push}
    terminate:
      kind: any
      of:
        # "the target object remains in a knocked-down orientation"
        - {kind: knocked_down, object: target, angle: 78, frames: 15}
        - {kind: timeout, seconds: 20}
  - name: text_to_motion
    skill: text_to_motion
    condition: {prompt: "a person jumping up and down, with their hands above their head."}
    terminate: {kind: never}
