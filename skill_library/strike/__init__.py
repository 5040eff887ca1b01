"""Stage 4's strike task: approach a target and knock it over, kicking or pushing (paper §F^tsk*, appendix "Strike").

Files: ``task.py`` (the training task: a free-jointed cylinder 0.5-10 m away, reset upright each episode; the
paper's reward ``0.6 r_rot + 0.2 r_vel + 0.1 r_prog + 0.1 r_toward`` minus the clipped energy, 1 once the
target is down; termination on a fall), ``encoder.py`` (the skill's checkpointed encoder: the frozen
text-to-motion prior with the kick or push prompt embeddings and the trained gates and residuals; the style
it was trained with in its config), ``skill.py`` (what the runtime calls). Trained by
``training/stages/strike.py`` (``training/configs/strike_kick_cpu.yaml`` / ``strike_push_cpu.yaml``); one
exported ``strike`` checkpoint holds one style, and the skill refuses units of the other.
"""
