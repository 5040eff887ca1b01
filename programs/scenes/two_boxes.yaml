# The scene of Prompt A, Two-Box Sequential Placement (programs/prompts/two_boxes.md).
objects:
  - {kind: platform, name: table1, size: [0.6, 0.8, 0.5], position: [1.0, 0.0, 0.0]}
  - {kind: box, name: box1, size: [0.4, 0.3, 0.3], position: [1.0, 0.0, 0.65]}
  # The desk: 0.7 m deep, 1.4 m wide (room for both boxes side by side), 0.75 m high.
  - {kind: platform, name: desk, size: [0.7, 1.4, 0.75], position: [3.5, 2.5, 0.0]}
  - {kind: platform, name: table2, size: [0.6, 0.8, 0.5], position: [1.0, 5.0, 0.0]}
  - {kind: box, name: box2, size: [0.4, 0.3, 0.3], position: [1.0, 5.0, 0.65], rgba: [0.85, 0.6, 0.25, 1.0]}
