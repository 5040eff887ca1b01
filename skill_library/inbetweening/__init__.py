"""Stage 3 of the paper, motion in-betweening (``F^moc`` with a temporally sparse goal): reach keyframe poses.

Files: ``goal.py`` (the keyframe goal: the next keyframe's pose against the character and its time
offset), ``encoder.py`` (two part-wise Transformers, the text-to-motion encoder's blocks with a
keyframe token for the language token), ``task.py`` (the training task: the tracking task's
episodes with a keyframe 5-30 frames ahead and a 30-step history for the student, the tracker's
goal for the teacher), ``policy.py`` (encoder + frozen decoder), ``skill.py`` (what the runtime
calls), ``eval.py`` (success at keyframes every 30 frames, keyframe pose error). Stage 3 distils
it from the frozen tracker (``training/stages/inbetweening.py``).
"""
