from declutter.cli.main import main
from declutter.evaluation.runner import dumps, summarize


def _fake_results(root, setting, completed):
    """A results folder as ``eval --all-settings`` writes it, from hand-made records."""
    folder = root / setting
    folder.mkdir(parents=True)
    records = [
        {
            "setting": setting,
            "episode": i,
            "completed": ok,
            "failure": None if ok else "step_budget",
            "position_error_cm": 0.5,
            "rotation_error_deg": 3.0,
            "planning_steps": 6,
            "lower_bound": 5,
            "grasp_attempts": 6,
            "grasp_successes": 5,
            "primitives": {"push": 1},
            "objects_lost": 0,
            "wall_time_s": 6.0,
            "decision_s": 1.0,
            "clutter": 0.2 * i,
        }
        for i, ok in enumerate(completed)
    ]
    (folder / "episodes.jsonl").write_text("".join(dumps(r) + "\n" for r in records))
    (folder / "summary.json").write_text(dumps(summarize(records, setting, "oracle", {})))


def test_report_rebuilds_table_and_plots_from_json(tmp_path, capsys):
    _fake_results(tmp_path, "rot", [True, True, True, False])
    _fake_results(tmp_path, "rot-clutter-sel", [True, False])
    assert main(["report", str(tmp_path)]) == 0
    table = (tmp_path / "table2.md").read_text()
    assert "| rot | oracle | 4 | 75.0 (96.7) | 30.1-95.4 |" in table  # with its 95 % Wilson interval
    assert "| rot-clutter-sel | oracle | 2 | 50.0 (85.7)" in table
    assert table.index("| rot |") < table.index("| rot-clutter-sel |")
    assert "| rot | 4 | 1 | 1 | 0 | 0 |" in (tmp_path / "failures.md").read_text()  # one out of steps
    for png in ("completion.png", "clutter.png", "steps.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*tmp*"))  # nothing half-written left behind
    assert "table:" in capsys.readouterr().out


def test_report_of_an_empty_folder_is_a_one_line_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no <setting>/summary.json" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
