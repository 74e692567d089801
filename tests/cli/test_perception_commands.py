import pytest

from declutter.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["data", "pictures"], "unknown data kind"),
        (["data", "segmentation", "--scenes", "0"], "--scenes must be at least 1"),
        (["data", "segmentation", "--topple", "2"], "--topple must be in [0, 1]"),
        (["eval-perception", "--matcher", "oracle"], "unknown matcher 'oracle' for eval-perception"),
        (["eval-perception", "--segmenter", "magic"], "unknown segmenter"),
        (["eval-perception", "--setting", "nope"], "unknown setting"),
        (["eval", "--segmenter", "magic", "--episodes", "1"], "unknown segmenter"),
        (
            ["eval", "--segmenter", "learned", "--sequencer", "oracle", "--episodes", "1"],
            "oracle sequencer reads poses",
        ),
        (["eval", "--segmenter", "geometric", "--matcher", "oracle", "--episodes", "1"], "oracle matcher needs"),
        (["train", "segmentation", "--data", "/no/such/data"], "no data folder"),
        (["train", "matcher", "--iterations", "0"], "--iterations must be >= 1"),
        (["train", "dreams"], "unknown part"),
    ],
)
def test_bad_perception_input_is_one_line(argv, message, capsys, tmp_path):
    if argv[0] == "train" and "--data" not in argv:
        (tmp_path / "d").mkdir()
        (tmp_path / "d" / "scene_00000.npz").write_bytes(b"")
        argv = argv + ["--data", str(tmp_path / "d")]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_agent_parts_resolve():
    from declutter.agents.registry import agent_label, describe_parts

    parts = describe_parts("oracle", segmenter="learned")
    assert parts["sequencer"] == "exact-ged" and parts["matcher"] == "learned"
    assert "segmenter" not in parts["ground_truth"] and "grasper" in parts["ground_truth"]
    assert describe_parts("oracle")["segmenter"].startswith("none")
    assert agent_label("oracle", None, "learned") == "oracle+seg-learned"
