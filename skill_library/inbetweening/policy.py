"""The in-betweening encoder over the frozen shared decoder: observation groups -> PD targets.

The same composition as the text-to-motion policy (``(PD targets, concatenated latents)`` of the
groups the encoder reads; the decoder reads ``proprioception``), so it is that class.
"""

from __future__ import annotations

from skill_library.text_to_motion.policy import TextToMotionPolicy


class InbetweeningPolicy(TextToMotionPolicy):
    """``(PD targets, concatenated latents)`` from the groups proprioception, history, goal (the keyframe), memory."""
