"""The report of a program run (``hetskills exec``'s results.json and table).

:func:`build_report` turns the executor's :class:`~.executor.UnitOutcome` rows (one per unit and
episode) into:

- ``units``: per unit, the success rate over the K episodes (the final attempt's verdict), the
  mean duration (of the episodes that ran it), the count of each failure reason, the attempts and
  what the failure policy did (retried / skipped / aborted, counts); ``judged``: the skill's verdicts
  (:meth:`~hetskills_runtime.skills.Skill.judge`) summed up over the episodes that have one, else None:
  ``episodes`` (how many have one), each number's mean over the episodes that give it, each string
  (the value where all agree, else ``{value: count}``). A ``text_to_motion`` unit's verdict is its
  text match, how well the motion matched the prompt (surviving the unit says nothing of it):
  ``text_rank`` (mean rank of the prompt among the candidate captions, 1 = best), ``text_r1`` /
  ``text_r5`` (share of the episodes whose prompt ranked <= 1 / <= 5), ``text_candidates`` (32: the
  prompt and 31 distractors), ``text_cosine`` (mean motion-prompt cosine), ``text_prompt``,
  ``text_scored`` (share of the judged episodes that got a rank; the others ran too short, the
  reason in ``text_unscored``); the rank means and shares are over the ranked episodes. A
  ``scene_interaction`` unit's verdict is the sit evaluation's rule (``hetskills eval hsi``): ``sat`` (share
  of the episodes whose pelvis rested on the seat for 1 s), ``stood`` (and then stood up), ``seated_s``;
- ``handoffs``: per unit boundary i -> i+1, among the episodes whose unit i succeeded and that ran
  unit i+1, how many had unit i+1's first attempt fail within ``window`` seconds of the switch (a
  fall, losing the condition, a timeout predicate or a simulation fault), with the reasons;
- ``completed_all``: the share of episodes whose every unit succeeded;
- ``episodes_detail``: every episode's rows (every attempt) and, with jitter, its layout offsets; a row's
  ``judged`` is the skill's verdict on that episode's last attempt (None: none; each attempt_log entry
  has its own ``judged`` where it got one).

:func:`report_table` formats the same numbers as a :class:`rich.table.Table` (with a "text match"
column when some unit has a text rank).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict

HANDOFF_WINDOW = 2.0  # s after a switch
NOT_RUN = "not run (aborted earlier)"


def failure_kind(reason: str) -> str:
    """fall, fault, timeout or lost (any other failure: the skill lost its condition)."""
    return reason if reason in ("fall", "fault", "timeout") else "lost"


def build_report(program, outcomes, episodes: int, *, seed: int = 0, jitter: float = 0.0, jitter_yaw: float = 0.0,
                 layout: list[dict] | None = None, window: float = HANDOFF_WINDOW) -> dict:
    by_unit = {i: sorted((o for o in outcomes if o.index == i), key=lambda o: o.episode) for i in range(len(program.units))}
    units = []
    for i, unit in enumerate(program.units):
        rows = by_unit[i]
        ran = [o for o in rows if o.attempts > 0]
        failures = Counter(o.ended_by for o in rows if not o.success)
        policy = Counter(o.policy for o in rows if o.policy)
        on_failure = unit.on_failure if isinstance(unit.on_failure, str) else {"retry": unit.on_failure.retry}
        units.append({
            "index": i, "name": rows[0].name if rows else unit.name, "skill": unit.skill, "on_failure": on_failure,
            "episodes": episodes, "ran": len(ran), "succeeded": sum(o.success for o in rows),
            "success_rate": sum(o.success for o in rows) / episodes,
            "mean_seconds": sum(o.seconds for o in ran) / len(ran) if ran else None,
            "failures": dict(sorted(failures.items())),
            "attempts": sum(o.attempts for o in rows), "policy": dict(sorted(policy.items())),
            "judged": judged_summary(rows),
        })
    handoffs = []
    for i in range(len(program.units) - 1):
        nxt = program.units[i + 1]
        before = {o.episode: o for o in by_unit[i]}
        eligible = [o for o in by_unit[i + 1] if o.attempts > 0 and before[o.episode].success]
        early = []
        for o in eligible:
            first = o.attempt_log[0] if o.attempt_log else {"success": o.success, "seconds": o.seconds, "ended_by": o.ended_by}
            if not first["success"] and first["seconds"] <= window + 1e-6:
                early.append(first["ended_by"])
        handoffs.append({
            "from": units[i]["name"], "to": units[i + 1]["name"], "from_previous": nxt.initialization.starts_from_previous,
            "window_s": window, "episodes": len(eligible), "failed_within_window": len(early),
            "rate": len(early) / len(eligible) if eligible else None,
            "reasons": dict(sorted(Counter(early).items())), "kinds": dict(sorted(Counter(map(failure_kind, early)).items())),
        })
    per_episode = []
    for e in range(episodes):
        rows = [o for o in outcomes if o.episode == e]
        per_episode.append({"episode": e, "completed": all(o.success for o in rows),
                            "units": [_row(o) for o in sorted(rows, key=lambda o: o.index)],
                            **({"layout": layout[e]} if layout and jitter > 0 else {})})
    completed = sum(p["completed"] for p in per_episode)
    return {
        "program": program.name, "episodes": episodes, "seed": seed, "jitter_m": jitter, "jitter_yaw_deg": jitter_yaw,
        "completed_all": completed / episodes, "completed_episodes": completed,
        "units": units, "handoffs": handoffs, "episodes_detail": per_episode,
    }


def judged_summary(outcomes) -> dict | None:
    """The judge's per-episode verdicts of one unit summed up (see the module doc); None when there are none."""
    verdicts = [o.judged for o in outcomes if getattr(o, "judged", None)]
    if not verdicts:
        return None
    out: dict = {"episodes": len(verdicts)}
    for key in dict.fromkeys(k for v in verdicts for k in v):
        values = [v[key] for v in verdicts if key in v and v[key] is not None]
        if key == "episodes" or not values:
            continue
        if all(isinstance(x, (int, float)) for x in values):
            out[key] = round(sum(float(x) for x in values) / len(values), 6)
        elif len(set(map(str, values))) == 1:
            out[key] = values[0]
        else:
            out[key] = dict(sorted(Counter(map(str, values)).items()))
    return out


def text_match_cell(judged: dict | None) -> str:
    """A unit's text match for the table: "R@1 / R@5, rank <mean rank>/<candidates>", "-" without one."""
    if not judged or "text_r1" not in judged:
        return "-" if not judged or "text_unscored" not in judged else "not scored (too short)"
    cell = f"{judged['text_r1']:.0%} / {judged['text_r5']:.0%}, rank {judged['text_rank']:.1f}/{judged['text_candidates']:g}"
    scored = judged.get("text_scored", 1.0)
    return cell + (f" ({scored:.0%} scored)" if scored < 1 else "")


def sitting_cell(judged: dict | None) -> str:
    """A scene-interaction unit's sit verdicts for the table: "sat 40%, stood up 10% (of 28)", "-" without them."""
    if not judged or "sat" not in judged:
        return "-"
    return f"sat {judged['sat']:.0%}, stood up {judged['stood']:.0%} (of {judged['episodes']})"


def _row(o) -> dict:
    d = asdict(o)
    for key in ("seconds", "started_s", "ended_s"):
        d[key] = round(d[key], 6)
    return d


def report_table(report: dict):
    """Two rich tables: the units, and the handoffs (None when the program has one unit)."""
    from rich.table import Table

    k = report["episodes"]
    units = Table(title=f"{report['program']}: {k} episode(s), {report['completed_episodes']}/{k} "
                        f"({report['completed_all']:.0%}) completed every unit")
    text = any(u.get("judged") and ("text_r1" in u["judged"] or "text_unscored" in u["judged"]) for u in report["units"])
    sit = any(u.get("judged") and "sat" in u["judged"] for u in report["units"])
    for col in ("unit", "skill", "success", "mean s", "failures (count)", "on failure") + (("text match R@1 / R@5",) if text else ()) \
            + (("sat / stood up",) if sit else ()):
        units.add_column(col)
    for u in report["units"]:
        fails = ", ".join(f"{r}: {c}" for r, c in u["failures"].items()) or "-"
        policy = ", ".join(f"{p} {c}" for p, c in u["policy"].items())
        on_failure = u["on_failure"] if isinstance(u["on_failure"], str) else f"retry {u['on_failure']['retry']}"
        mean = "-" if u["mean_seconds"] is None else f"{u['mean_seconds']:.2f}"
        units.add_row(str(u["name"]), u["skill"], f"{u['succeeded']}/{k} ({u['success_rate']:.0%})", mean, fails,
                      on_failure + (f" ({policy})" if policy else ""), *((text_match_cell(u.get("judged")),) if text else ()),
                      *((sitting_cell(u.get("judged")),) if sit else ()))
    if not report["handoffs"]:
        return units, None
    hand = Table(title=f"handoffs: next unit failed within {report['handoffs'][0]['window_s']:g} s of the switch")
    for col in ("switch", "start", "failed early", "reasons"):
        hand.add_column(col)
    for h in report["handoffs"]:
        rate = "-" if h["rate"] is None else f"{h['failed_within_window']}/{h['episodes']} ({h['rate']:.0%})"
        reasons = ", ".join(f"{r}: {c}" for r, c in h["reasons"].items()) or "-"
        hand.add_row(f"{h['from']} -> {h['to']}", "from previous" if h["from_previous"] else "spawn", rate, reasons)
    return units, hand
