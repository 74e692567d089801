import json

from declutter.evaluation.runner import evaluate, read_episodes
from declutter.tasks.settings import TaskSetting

TINY = TaskSetting("rot", (3, 3), None, max_steps=8)


def _strip(path):
    out = []
    for r in read_episodes(path):
        r = {k: v for k, v in r.items() if k not in ("wall_time_s", "decision_s")}
        out.append(json.dumps(r, sort_keys=True))
    return sorted(out)


def test_same_seed_same_episodes_and_resume(tmp_path):
    a = evaluate(TINY, "oracle", 2, 5, 1, tmp_path / "a", "test", progress=False)
    evaluate(TINY, "oracle", 1, 5, 1, tmp_path / "b", "test", progress=False)
    b = evaluate(TINY, "oracle", 2, 5, 1, tmp_path / "b", "test", progress=False)  # resumes
    assert _strip(tmp_path / "a" / "episodes.jsonl") == _strip(tmp_path / "b" / "episodes.jsonl")
    assert a["episodes"] == b["episodes"] == 2
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    for key in (
        "setting",
        "agent",
        "episodes",
        "completion_rate",
        "position_error_cm",
        "rotation_error_deg",
        "planning_steps",
        "steps_over_lower_bound",
        "grasp_success_rate",
        "seconds_per_step",
    ):
        assert key in summary


def test_only_reruns_the_chosen_episodes_as_a_full_run_has_them(tmp_path):
    evaluate(TINY, "oracle", 3, 5, 1, tmp_path / "all", "test", progress=False)
    s = evaluate(TINY, "oracle", 3, 5, 1, tmp_path / "some", "test", progress=False, only=[2])
    some = read_episodes(tmp_path / "some" / "episodes.jsonl")
    assert [r["episode"] for r in some] == [2] and s["episodes"] == 1
    full = [r for r in _strip(tmp_path / "all" / "episodes.jsonl") if '"episode": 2,' in r]
    assert _strip(tmp_path / "some" / "episodes.jsonl") == full


def test_graph_sequencer_runs_a_physical_episode(tmp_path):
    """The exact-GED sequencer on oracle masks, swapped into the oracle agent, in the real loop."""
    s = evaluate(TINY, "oracle", 1, 5, 1, tmp_path / "g", "test", progress=False, sequencer="exact-ged")
    rec = read_episodes(tmp_path / "g" / "episodes.jsonl")[0]
    assert rec["agent"] == s["agent"] == "oracle+exact-ged"
    assert rec["planning_steps"] >= 1 and "failure" in rec
    assert s["parts"]["sequencer"] == "exact-ged" and "sequencer" not in s["parts"]["ground_truth"]
    assert s["parts"]["segmenter"] == "oracle" and "segmenter" in s["parts"]["ground_truth"]


def test_a_resumed_run_keeps_only_records_of_the_parts_it_runs():
    """``learned`` meant other parts before session 41: its old records are not resumed into a
    run of today's defaults, while a record naming the same parts is."""
    from declutter.agents.registry import describe_parts
    from declutter.evaluation.runner import run_filter

    old = {"seed": 0, "setting": "rot", "agent": "learned"}  # written before records carried parts
    plain = run_filter("rot", 0, "learned", (None,) * 5)
    assert not plain(old)
    assert plain({**old, "parts": describe_parts("learned")})
    assert not plain({**old, "seed": 1, "parts": describe_parts("learned")})
    old_parts = run_filter("rot", 0, "learned", (None, "learned", "learned", None, None))
    assert not old_parts(old)  # another label, though the same parts
    explicit = {"seed": 0, "setting": "rot", "agent": "learned+seg-learned-edge+match-learned-claim"}
    flags = (None, "learned-edge", "learned-claim", None, None)
    # Written without parts, it ran that day's default sequencer (simgnn); since session 47 the
    # default is simgnn-strays-first, so it is not part of a run of these flags now ...
    assert not run_filter("rot", 0, "learned", flags)(explicit)
    # ... while one that names the parts it ran is.
    assert run_filter("rot", 0, "learned", flags)({**explicit, "parts": describe_parts("learned", *flags)})
    edge_only = {**explicit, "agent": "learned+seg-learned-edge"}  # ran the old default matcher
    assert not run_filter("rot", 0, "learned", (None, "learned-edge", None, None, None))(edge_only)
