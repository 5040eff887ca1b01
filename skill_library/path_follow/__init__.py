"""Stage 4's first downstream task, path following with language-guided composition (paper §F^tsk*).

Files: ``task.py`` (the training task: a random 2-D path, a target moving along it, the paper's
reward ``exp(-d^2)`` minus the clipped leg energy, termination 1.5 m off the target or on a fall),
``encoder.py`` (the skill's checkpointed encoder: the frozen text-to-motion prior with its prompt
embeddings and the trained gates and residuals, :mod:`skill_library.language_guided`), ``skill.py``
(what the runtime calls: a timed path from waypoints, a path marker or toward a target). Trained by
``training/stages/path_follow.py`` (a :class:`~training.stages.downstream.DownstreamStage`: PPO exploring in
latent space, the prior and decoder frozen).
"""
