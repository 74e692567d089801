"""``declutter eval`` (one worker: in this process) with a line on stderr wherever a volume
rule of ``tracking`` changed a decision: REIDVOL (re-identification by look), KNOCKVOL (a
knocked object's successor). A session-36 script, as run at 08cd42e (at 5b9ddd6 the successor
rule took the heights, not ``alike``):

    PYTHONPATH=src python results/learned-experiments/s36-volume/eval_logging_volume_rules.py \
        eval --setting rot-clutter-sel --agent learned --matcher learned-volume --episodes 20 --seed 0 --workers 1 --out DIR
"""

import sys

from declutter.perception.matching import tracking as T

orig = T._moved_successor


def ms(labels, before, j, g, new, gone, goal_labels, cfg, alike=None):
    out = orig(labels, before, j, g, new, gone, goal_labels, cfg, alike)
    old = orig(labels, before, j, g, new, gone, goal_labels, cfg, None)
    if out != old:
        print(f"KNOCKVOL goal {g}: {old} -> {out}", file=sys.stderr, flush=True)
    return out


T._moved_successor = ms
orig_re = T.reidentified


def re(new, gone, appearance, same_look, alike=None):
    out = orig_re(new, gone, appearance, same_look, alike)
    old = orig_re(new, gone, appearance, same_look, None)
    if out != old:
        print(f"REIDVOL {old} -> {out}", file=sys.stderr, flush=True)
    return out


T.reidentified = re
from declutter.cli.main import main

sys.argv = ["declutter", *sys.argv[1:]]
main()
