# A program that runs with the skills trained so far: three tracking units over clips of
# the starter library (`hetskills data list`). The first starts from the wave clip's first
# frame; each later one starts from the previous unit's final state (its clip is moved to
# the character's position and heading) and ends when its clip has played to the end.
# The walk comes last and is bn2_walk_normal_001, the one walk of the library that starts
# from standing: every walk clip ends mid-stride, and a standing clip after one asks the
# tracker to stop a 1.3 m/s walk within a few frames, which it cannot (no clip shows it).
name: demo_tracking
description: A humanoid waves with both hands, bows, then walks off, tracking three clips of the starter library.
units:
  - name: wave
    skill: tracking
    initialization:
      spawn: {pose: {clip: bn2_wave-both-hands_normal_001, time: 0.0}}
    condition: {clip: bn2_wave-both-hands_normal_001}
    terminate: {kind: schedule_complete}
  - name: bow
    skill: tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn1_bow_normal_001}
    terminate: {kind: schedule_complete}
  - name: walk
    skill: tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn2_walk_normal_001}
    terminate: {kind: schedule_complete}
