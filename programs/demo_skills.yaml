# The demo of heterogeneous skills over one frozen decoder: tracking, then text-to-motion (one
# prompt for the whole body, then separate arm and body prompts), then tracking again, then the two
# motion-completion skills: in-betweening (three keyframes of a walk with a left turn, 0-2 s) and VR
# tracking (the rest of that turn, from 2 s: its head and hands, aligned to the character; the rest
# of the body is the skill's own). Every unit after the first starts from the previous unit's final state; at each
# boundary the executor swaps the skill encoder and keeps the decoder. The prompts are in-place
# motions: the shipped text-to-motion student follows those (every in-place test clip), not yet
# locomotion prompts (docs/text_to_motion.md), so the walk is a tracking unit.
name: demo_skills
description: A humanoid waves (tracking), raises both hands and waves its right hand while standing (text to motion), walks off (tracking), walks a left turn through three keyframes (motion in-betweening), then walks out of the turn following a headset's head and hands (VR tracking).
units:
  - name: wave
    skill: tracking
    initialization:
      spawn: {pose: {clip: bn2_wave-both-hands_normal_001, time: 0.0}}
    condition: {clip: bn2_wave-both-hands_normal_001}
    terminate: {kind: schedule_complete}
  - name: raise_hands
    skill: text_to_motion
    initialization: {from_previous: true, memory: keep}
    condition: {prompt: a person raises both hands}
    terminate: {kind: duration, seconds: 3.0}
  - name: wave_right_hand
    skill: text_to_motion
    initialization: {from_previous: true, memory: keep}
    condition: {arm_prompt: a person waves the right hand, body_prompt: a person stands still}
    terminate: {kind: duration, seconds: 3.0}
  - name: walk
    skill: tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn2_walk_normal_001}
    terminate: {kind: schedule_complete}
  - name: keyframed_turn
    skill: inbetweening
    initialization: {from_previous: true, memory: keep}
    condition:
      keyframes:
        - {clip: bn2_walk-turn-left_normal_005, time: 0.0, offset: 0.5}
        - {clip: bn2_walk-turn-left_normal_005, time: 1.0, offset: 1.0}
        - {clip: bn2_walk-turn-left_normal_005, time: 2.0, offset: 1.0}
    terminate: {kind: schedule_complete}
  - name: headset
    skill: vr_tracking
    initialization: {from_previous: true, memory: keep}
    condition: {clip: bn2_walk-turn-left_normal_005, start: 2.0, align: character}
    terminate: {kind: schedule_complete}
