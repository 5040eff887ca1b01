"""Stage 3 of the paper, VR tracking (``F^moc`` with a spatially sparse goal): follow the head and both hands.

Files: ``goal.py`` (the sparse goal: the next reference frame's Head, L_Hand and R_Hand against the
character), ``encoder.py`` (the four-layer MLP prior), ``task.py`` (the training task: the tracking
task's episodes with the sparse goal for the student and the tracker's goal for the teacher),
``policy.py`` (encoder + frozen decoder), ``skill.py`` (what the runtime calls), ``eval.py``
(success on the tracked points, full-body MPJPE). Stage 3 distils it from the frozen tracker
(``training/stages/vr_tracking.py``).
"""
