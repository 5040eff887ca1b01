# The scene of Prompt B, From Sitting to Striking and Celebration (programs/prompts/sit_strike_celebrate.md).
objects:
  # yaw pi: a sitter faces -x, toward the origin where the humanoid starts.
  - {kind: chair, name: chair, position: [3.0, 0.0, 0.0], yaw: 3.14159}
  - {kind: strike_target, name: target, position: [0.5, -2.5, 0.0]}
