import pytest

from declutter.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval-grasp", "--clutter", "medium"], "unknown clutter"),
        (["eval-grasp", "--scenes", "0"], "--scenes must be at least 1"),
        (["eval-grasp", "--grasper", "magic"], "unknown grasper"),
        (["eval-grasp", "--weights", "/no/such/model"], "no push/grasp weights"),
        (["eval-grasp", "--grasper", "heuristic", "--weights", "/x"], "--weights is for --grasper learned"),
        (["eval-grasp", "--grasper", "heuristic", "--objects", "/no/such/objects"], "objects"),
        (["eval", "--grasper", "magic", "--episodes", "1"], "unknown grasper"),
        (["train", "push-grasp", "--iterations", "0"], "--iterations must be >= 1"),
        (["train", "push-grasp", "--trunk", "densenet"], "unknown trunk"),
        (["train", "push-grasp", "--resume", "--restart"], "contradict"),
    ],
)
def test_bad_grasp_input_is_one_line(argv, message, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_eval_grasp_writes_scenes_and_summary(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(["eval-grasp", "--clutter", "sparse", "--scenes", "1", "--grasper", "heuristic", "--out", str(out)]) == 0
    )
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenes"] == 1 and summary["parts"]["grasper"] == "heuristic"
    assert 0.0 <= summary["target_pick_success"] <= 1.0
    assert len((out / "scenes.jsonl").read_text().splitlines()) == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval-place", "--scenes", "0"], "--scenes must be at least 1"),
        (["eval-place", "--weights", "/no/such/model"], "no place weights"),
        (["train", "place", "--data", "/no/such/data"], "no data folder"),
        (["eval", "--placer", "magic", "--episodes", "1"], "unknown placer"),
        (["eval", "--placer", "learned", "--segmenter", "learned", "--episodes", "1"], "needs instance masks"),
    ],
)
def test_bad_place_input_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    import declutter.agents.placers.learned as learned

    if "--weights" not in argv and argv[0] != "train":  # pretend weights are shipped: the check under test comes after
        from declutter.policies.place import PlaceConfig, PlaceNet

        fake = tmp_path / "w"
        PlaceNet(PlaceConfig(features=4, widths=(4, 8), crop=21)).save_pretrained(fake)
        monkeypatch.setattr(learned, "DEFAULT_WEIGHTS", fake)
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
