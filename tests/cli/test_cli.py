import pytest

from declutter.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "--setting", "nope", "--episodes", "1"], "unknown setting"),
        (["eval", "--agent", "nobody", "--episodes", "1"], "unknown agent"),
        (["eval", "--episodes", "-3"], "--episodes must be >= 0"),
        (["eval", "--objects", "/no/such/folder", "--episodes", "1"], "objects folder does not exist"),
        (["eval", "--out", "/proc/forbidden/out", "--episodes", "1"], "cannot create output folder"),
        (["eval", "--episodes", "5", "--only", "2,x"], "--only takes episode indices"),
        (["eval", "--episodes", "5", "--only", "3-9"], "are not below --episodes 5"),
        (["eval", "--episodes", "5", "--only", "4-2"], "runs backwards"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(argv, message, capsys, tmp_path):
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o" / "summary.json").exists()


def test_empty_objects_folder(tmp_path, capsys):
    (tmp_path / "objs").mkdir()
    assert main(["eval", "--objects", str(tmp_path / "objs"), "--episodes", "1", "--out", str(tmp_path / "o")]) == 2
    assert "no valid object URDF" in capsys.readouterr().err


def test_the_demo_runs_the_learned_agent_by_default():
    """The learned agent beats the oracle-free baseline parts (README, session 25)."""
    from declutter.cli.main import build_parser

    assert build_parser().parse_args(["demo"]).agent == "learned"


@pytest.mark.parametrize("command", ["eval", "eval-perception"])
def test_help_names_every_registered_segmenter_and_matcher(command, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # no line breaks inside hyphenated names
    from declutter.perception.registry import LEARNED_MATCHERS, MATCHERS, SEGMENTERS

    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in (*SEGMENTERS, *(MATCHERS if command == "eval" else LEARNED_MATCHERS)):
        assert f"{name} (" in text, name


@pytest.mark.slow
def test_the_demo_writes_its_pictures_and_which_parts_ran(tmp_path):
    import json

    from declutter.evaluation.demo import run_demo

    paths = run_demo(tmp_path, setting="rot", agent="oracle")
    assert {"goal_image", "animation", "final_image", "metrics"} <= set(paths)
    metrics = json.loads(paths["metrics"].read_text())
    assert metrics["parts"]["ground_truth"] == ["grasper", "matcher", "placer", "segmenter", "sequencer"]
