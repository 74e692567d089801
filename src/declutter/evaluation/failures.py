"""Where failed episodes ended: a census of the ``unfinished`` objects in episode records.

Every record lists the goals left unfilled and the objects out of place (``unfinished`` in
``tasks/metrics.py``). Counting where those objects ended (the bin, the hand, fallen off the
table, off the workspace beyond the arm's reach or within it, still on the workspace) over a
setting's failed episodes says which part to mend next; ``declutter report`` writes the table
beside Table 2.
"""

from __future__ import annotations

from collections import Counter

from declutter.perception.inputs import within_stray_reach

HAND_HEIGHT_M = 0.2  # an object this high up at the end hangs in the (open) hand
# "out of reach": off the workspace where no stray is brought back from (``STRAY_REACH``, the
# arm's top-down reach on the table), told by the record's ``xy_m`` (records since session 40);
# an older record's object off the workspace counts as "off the workspace".
PLACES = ("in the bin", "in the hand", "off the table", "out of reach", "off the workspace", "on the workspace")
REASONS = ("step_budget", "nothing left to do")


def where(obj: dict) -> str:
    """Where an ``unfinished`` entry ended, one of ``PLACES``."""
    if obj.get("in_bin"):
        return "in the bin"
    if obj.get("lost"):
        return "off the table"
    if obj.get("height_m", 0.0) > HAND_HEIGHT_M:
        return "in the hand"
    if not obj.get("in_workspace", True):
        xy = obj.get("xy_m")
        if xy is not None and not within_stray_reach(*xy):
            return "out of reach"
        return "off the workspace"
    return "on the workspace"


def census(records: list[dict]) -> dict:
    """Failed episodes by reason, and the unfinished targets and non-targets by place."""
    failed = [r for r in records if not r.get("completed")]
    reasons = Counter(r.get("failure") if r.get("failure") in REASONS else "other" for r in failed)
    objects = {"targets": Counter(), "non_targets": Counter()}
    for r in failed:
        for obj in r.get("unfinished", []):
            objects["targets" if obj.get("target") else "non_targets"][where(obj)] += 1
    return {
        "episodes": len(records),
        "failed": len(failed),
        "reasons": {k: reasons.get(k, 0) for k in (*REASONS, "other")},
        "failed_episodes": [r.get("episode") for r in failed],
        **{kind: {p: c.get(p, 0) for p in PLACES} for kind, c in objects.items()},
    }


def census_markdown(rows: list[tuple[str, dict]]) -> str:
    """One line per (setting, census): the counts ``census`` makes."""
    places = " / ".join(p.removeprefix("in the ").replace(" the ", " ") for p in PLACES)
    out = [
        "Failed episodes by reason, and where their unfinished objects ended "
        f"({places}; from each record's `unfinished`).",
        "",
        "| setting | episodes | failed | out of steps | nothing left to do | other "
        f"| targets ({places}) | non-targets ({places}) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in rows:
        r = c["reasons"]
        t = " / ".join(str(c["targets"][p]) for p in PLACES)
        n = " / ".join(str(c["non_targets"][p]) for p in PLACES)
        out.append(
            f"| {name} | {c['episodes']} | {c['failed']} | {r['step_budget']} | {r['nothing left to do']} "
            f"| {r['other']} | {t} | {n} |"
        )
    return "\n".join(out) + "\n"
