"""Stage 3 of the paper, human-scene interaction (``F^moc`` trained with PPO): sit on chairs, lie on couches.

Files: ``task.py`` (the training task: the in-betweening task's keyframes, 5-30 frames ahead, on
the library's SAMP sit / lie-down clips with their fitted furniture placed, the tracking reward
without the root-height and contact terms), ``encoder.py`` (the in-betweening encoder under its
own condition), ``policy.py`` (encoder + frozen decoder), ``skill.py`` (what the runtime calls:
a schedule of poses relative to a chair or platform of the program scene), ``eval.py`` (sat on
the seat / lay on the couch, keyframe error). Trained by ``training/stages/scene_interaction.py``.
"""
