# The paper's main long-horizon example (Prompt: Long-Horizon Skill Composition):
# pick up a box from a source table, carry it to a target platform, put it down,
# walk to a chair, turn / sit down / stand up, then cartwheel until stopped.
name: long_horizon
description: >-
  A humanoid retrieves a box from a source table, transports it to a nearby target
  platform, moves toward a chair, interacts with the scene, and finally performs an
  open-ended text-conditioned motion.
scene:
  objects:
    # Source table: 0.6 m deep (x), 0.8 m wide, top 0.5 m above the floor; the box rests on it.
    - {kind: platform, name: source_table, size: [0.6, 0.8, 0.5], position: [1.2, 0.0, 0.0]}
    - {kind: box, name: box1, size: [0.4, 0.3, 0.3], position: [1.2, 0.0, 0.65]}
    - {kind: platform, name: target_platform, size: [0.6, 0.8, 0.5], position: [4.0, 2.0, 0.0]}
    # A sitter faces +x (yaw 0): "in front of the chair" is +x in the chair's frame.
    - {kind: chair, name: chair, position: [0.5, 4.5, 0.0], yaw: 0.0}
units:
  - name: pick_up_box1
    skill: pick_up
    initialization:
      # Next to the source table with the box, on the side toward the origin, facing it.
      spawn: {near: source_table}
    condition: {object: box1}
    terminate:
      kind: any
      of:
        # "stably lifts the box for several consecutive frames"
        - {kind: lifted, object: box1, height: 0.3, frames: 10}
        - {kind: timeout, seconds: 20}

  - name: carry_box1
    skill: carry_to
    condition:
      object: box1
      # A path generated from the current position to the front of the target platform.
      target: {object: target_platform, offset: [-0.8, 0.0]}
      max_speed: 1.0
      max_acceleration: 1.0
    terminate:
      kind: any
      of:
        # "reaches the neighborhood of the target platform"
        - {kind: reached, target: target_platform, radius: 1.0, frames: 5}
        - {kind: timeout, seconds: 30}

  - name: put_down_box1
    skill: put_down
    condition: {object: box1, target: target_platform, placement: [0.0, 0.0]}
    terminate:
      kind: any
      of:
        # "successfully placed for several consecutive frames"
        - {kind: placed, object: box1, on: target_platform, frames: 10, released: true}
        - {kind: timeout, seconds: 20}

  - name: walk_to_chair
    skill: path_follow
    condition:
      target: {object: chair, offset: [0.8, 0.0]}
      max_speed: 1.2
      max_acceleration: 1.0
    terminate:
      kind: any
      of:
        - {kind: reached, target: {object: chair, offset: [0.8, 0.0]}, radius: 0.3, frames: 5}
        - {kind: timeout, seconds: 30}

  - name: sit_on_chair
    skill: scene_interaction
    condition:
      object: chair
      # Turn toward the chair (back to the seat), sit down, stand up: one duration per target pose.
      schedule:
        - {pose: turn, duration: 1.5}
        - {pose: sit, duration: 2.0}
        - {pose: stand, duration: 2.0}
    terminate: {kind: schedule_complete}

  - name: text_to_motion
    skill: text_to_motion
    # "Set both prompts to 'a person doing cartwheel'"
    condition: {arm_prompt: a person doing cartwheel, body_prompt: a person doing cartwheel}
    terminate: {kind: never}
