# Prompt A of the paper's appendix: Two-Box Sequential Placement. Pick up the first box
# from the first source table, carry it to the desk and put it down; walk to the second
# source table; pick up, carry and put down the second box on the same desk.
name: two_boxes
description: >-
  A humanoid retrieves a box from the first source table, transports it to a target desk,
  walks to a second source table, retrieves the second box, and transports it to the same
  target desk.
scene:
  objects:
    - {kind: platform, name: table1, size: [0.6, 0.8, 0.5], position: [1.0, 0.0, 0.0]}
    - {kind: box, name: box1, size: [0.4, 0.3, 0.3], position: [1.0, 0.0, 0.65]}
    # The desk: 0.7 m deep, 1.4 m wide (room for both boxes side by side), 0.75 m high.
    - {kind: platform, name: desk, size: [0.7, 1.4, 0.75], position: [3.5, 2.5, 0.0]}
    - {kind: platform, name: table2, size: [0.6, 0.8, 0.5], position: [1.0, 5.0, 0.0]}
    - {kind: box, name: box2, size: [0.4, 0.3, 0.3], position: [1.0, 5.0, 0.65], rgba: [0.85, 0.6, 0.25, 1.0]}
units:
  # Box 1
  - name: pick_up_box1
    skill: pick_up
    initialization:
      spawn: {near: table1}
    condition: {object: box1}
    terminate:
      kind: any
      of:
        - {kind: lifted, object: box1, height: 0.3, frames: 10}
        - {kind: timeout, seconds: 20}
  - name: carry_box1
    skill: carry_to
    condition:
      object: box1
      target: {object: desk, offset: [-0.85, 0.0]}
      max_speed: 1.0
    terminate:
      kind: any
      of:
        - {kind: reached, target: desk, radius: 1.0, frames: 5}
        - {kind: timeout, seconds: 30}
  - name: put_down_box1
    skill: put_down
    # The first placement position: the right half of the desk (-y in its frame).
    condition: {object: box1, target: desk, placement: [0.0, -0.35]}
    terminate:
      kind: any
      of:
        - {kind: placed, object: box1, on: desk, frames: 10}
        - {kind: timeout, seconds: 20}

  # Walk to the second source table.
  - name: walk_to_table2
    skill: path_follow
    condition:
      target: {object: table2, offset: [-0.8, 0.0]}
      max_speed: 1.2
    terminate:
      kind: any
      of:
        - {kind: reached, target: table2, radius: 1.0, frames: 5}
        - {kind: timeout, seconds: 30}

  # Box 2: the same pick-up, carry-to and put-down procedure.
  - name: pick_up_box2
    skill: pick_up
    condition: {object: box2}
    terminate:
      kind: any
      of:
        - {kind: lifted, object: box2, height: 0.3, frames: 10}
        - {kind: timeout, seconds: 20}
  - name: carry_box2
    skill: carry_to
    condition:
      object: box2
      target: {object: desk, offset: [-0.85, 0.0]}
      max_speed: 1.0
    terminate:
      kind: any
      of:
        - {kind: reached, target: desk, radius: 1.0, frames: 5}
        - {kind: timeout, seconds: 30}
  - name: put_down_box2
    skill: put_down
    # The second placement position: the left half of the desk (+y).
    condition: {object: box2, target: desk, placement: [0.0, 0.35]}
    terminate:
      kind: any
      of:
        - {kind: placed, object: box2, on: desk, frames: 10}
        - {kind: timeout, seconds: 20}
