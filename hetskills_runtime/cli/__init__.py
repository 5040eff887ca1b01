"""The ``hetskills`` command line: ``app`` and the commands of the modules beside it.

common.py   consoles, one-line errors, the --library option
data.py     ``data build|check|list|caption|render``: the motion library
sim.py      ``sim hold``: simulation checks
tracking.py ``eval tracking`` and ``track``: evaluate and watch a tracking policy
text_to_motion.py ``eval t2m`` and ``t2m``: evaluate the text-to-motion skill, render one prompt
motion_completion.py ``eval vr|inbetween|hsi``, ``vr``, ``inbetween``: evaluate and watch the stage-3 skills
lafan.py    ``eval lafan``: the LAFAN1 in-betweening benchmark
downstream.py ``eval task``: evaluate a stage-4 downstream skill in its training task
programs.py ``schema``, ``validate``, ``plan``, ``exec``, ``render``: skill programs and their recordings
demo.py     ``demo``: the main job on the embedded default
"""

from __future__ import annotations

import os

import typer

from . import data, demo, downstream, lafan, motion_completion, programs, sim, text_to_motion, tracking  # noqa: F401  (they add `eval lafan|vr|inbetween|hsi|task`)

os.environ.setdefault("MUJOCO_GL", "egl")

app = typer.Typer(add_completion=False, no_args_is_help=True, help="HetSkills: composable physics-based character skills.")
# Commands are listed in this order in `hetskills --help` (the groups after them).
app.command("demo")(demo.demo)
app.command("track")(tracking.track)
app.command("t2m")(text_to_motion.t2m)
app.command("vr")(motion_completion.vr)
app.command("inbetween")(motion_completion.inbetween)
app.command("render")(programs.render)
app.command("schema")(programs.schema)
app.command("validate")(programs.validate)
app.command("plan")(programs.plan_command)
app.command("exec")(programs.exec_program)
app.add_typer(data.data_app, name="data")
app.add_typer(sim.sim_app, name="sim")
app.add_typer(tracking.eval_app, name="eval")


def main() -> None:  # pragma: no cover
    app(prog_name="hetskills")

