# The scene of the paper's main long-horizon example (programs/prompts/long_horizon.md).
objects:
  # Source table: 0.6 m deep (x), 0.8 m wide, top 0.5 m above the floor; the box rests on it.
  - {kind: platform, name: source_table, size: [0.6, 0.8, 0.5], position: [1.2, 0.0, 0.0]}
  - {kind: box, name: box1, size: [0.4, 0.3, 0.3], position: [1.2, 0.0, 0.65]}
  - {kind: platform, name: target_platform, size: [0.6, 0.8, 0.5], position: [4.0, 2.0, 0.0]}
  # A sitter faces +x (yaw 0): "in front of the chair" is +x in the chair's frame.
  - {kind: chair, name: chair, position: [0.5, 4.5, 0.0], yaw: 0.0}
