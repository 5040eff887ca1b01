# The paper's Text-Conditioned Motion Sequence: three text-to-motion units, switching the
# language embedding after each one's duration.
name: punch_kick_cartwheel
description: >-
  A humanoid sequentially performs three text-conditioned motions, including punching,
  kicking, and cartwheeling, each for a specified duration.
units:
  - name: punch
    skill: text_to_motion
    condition: {prompt: person was fighting with a left punch}
    terminate: {kind: duration, seconds: 5}
  - name: forward_kick
    skill: text_to_motion
    condition: {prompt: a person kicks forward.}
    terminate: {kind: duration, seconds: 3}
  - name: cartwheel
    skill: text_to_motion
    condition: {prompt: a person does a cartwheel.}
    terminate: {kind: duration, seconds: 5}
