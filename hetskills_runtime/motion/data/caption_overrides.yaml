# Hand-written captions that replace the motion captioner's (hetskills_runtime/motion/captioner.py)
# for listed clips or segments. Read by `hetskills data build` and `hetskills data caption`;
# the loader is hetskills_runtime/motion/caption_overrides.py.
#
# Each entry:
#   clip:       a take id (e.g. lafan_obstacles1_subject5) together with start and end, or a clip or
#               segment id itself (e.g. lafan_obstacles1_subject5_s002), with start and end optional
#   start, end: seconds into the take: the segment's span, `take_start` and `take_start + duration`
#               in the library's manifest.json (matched within 0.5 s)
#   sentences:  the captions, a non-empty list of short English sentences
#
# Example (not active):
# overrides:
#   - clip: lafan_obstacles1_subject5
#     start: 17.87
#     end: 27.8
#     sentences:
#       - a person climbs over an obstacle, then walks on
#       - someone vaults over a low wall and keeps walking
#   - clip: samp_armchair001_s001
#     sentences:
#       - a person sits down in an armchair

overrides: []
