# Ours: the scene-interaction unit of the paper's long-horizon programs alone. The humanoid stands 0.8 m in front
# of a chair, facing it (as the walk to the chair leaves it), turns, sits down, holds the seated pose and stands up.
name: sit_down_stand_up
description: A humanoid in front of a chair turns around, sits down, stays seated for a moment and stands up.
scene:
  objects:
    # yaw pi: a sitter faces -x, toward where the humanoid starts.
    - {kind: chair, name: chair, position: [3.0, 0.0, 0.0], yaw: 3.14159}
units:
  - name: sit_on_chair
    skill: scene_interaction
    initialization:
      spawn: {position: [2.2, 0.0], heading: 0.0}   # 0.8 m in front of the seat, facing the chair
    condition:
      object: chair
      schedule:
        - {pose: turn, duration: 1.5}
        - {pose: sit, duration: 2.5}
        - {pose: sit, duration: 1.0}
        - {pose: stand, duration: 2.0}
    terminate: {kind: schedule_complete}
