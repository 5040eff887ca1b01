# A program that runs with the skills trained so far: three tracking units over clips of
# the starter library (`hetskills data list`). The first starts from the walk clip's first
# frame; each later one starts from the previous unit's final state (its clip is moved to
# the character's position and heading) and ends when its clip has played to the end.
name: demo_tracking
description: A humanoid walks, waves with both hands, then bows, tracking three clips of the starter library.
units:
  - name: walk
    skill: tracking
    initialization:
      spawn: {pose: {clip: bn1_walk_normal_001, time: 0.0}}
    condition: {clip: bn1_walk_normal_001}
    terminate: {kind: schedule_complete}
  - name: wave
    skill: tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn2_wave-both-hands_normal_001}
    terminate: {kind: schedule_complete}
  - name: bow
    skill: tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn1_bow_normal_001}
    terminate: {kind: schedule_complete}
