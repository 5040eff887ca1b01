"""Stage 4's pick-and-place tasks, three skills (paper appendix "Downstream Task Rewards and Settings", Pick-and-Place).

Files: ``common.py`` (the shared geometry and reward terms: grasp points on opposite box faces, ``r_grasp``,
``r_force`` with the both-hands-close indicator, ``r_face``, ``r_lift``, energy; the holding start pose),
``task_base.py`` (the box and the mocap platforms of a training world, start poses, observations),
``task_pick_up.py``, ``task_carry_to.py``, ``task_put_down.py`` (the training tasks), ``encoder.py`` (the
language-guided encoders under the conditions ``pick_up``, ``carry_to``, ``put_down``), ``skill.py`` (what the
runtime calls). Trained by ``training/stages/pick_place.py`` (PPO exploring in latent space over the frozen
text-to-motion prior and shared decoder, ``training/train_pick_place.py --task ...``).
"""
