import pytest

from declutter.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "--sequencer", "psychic", "--episodes", "1"], "unknown sequencer"),
        (["graph", "--setting", "nope"], "unknown setting"),
        (["train", "grasping"], "unknown part"),
        (["train", "sequencer", "--scenes", "0"], "must be >= 1"),
        (["bench-ged", "--pairs", "/no/such/pairs.jsonl"], "no pairs file"),
        (["bench-sequencer", "--sequencers", "oracle"], "reads poses"),
        (["eval-sequencing", "--sequencers", "none,psychic"], "unknown sequencer"),
    ],
)
def test_bad_graph_command_input(argv, message, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_graph_picture(tmp_path, capsys):
    assert main(["graph", "--setting", "rot-sel", "--seed", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    png = tmp_path / "graph_rot-sel_seed1_ep0.png"
    assert png.stat().st_size > 10_000 and str(png) in out
    assert "accessibility: current" in out


def test_bench_ged_on_random_pairs(tmp_path, capsys):
    # networkx's timeout is wall-clock: 10 s let a loaded machine (session 37, tests beside
    # two eval workers) skip all three comparisons; on an idle one each takes a few seconds
    assert main(["bench-ged", "--random-pairs", "3", "--nx-timeout", "30", "--out", str(tmp_path)]) == 0
    import json

    result = json.loads((tmp_path / "ged_benchmark.json").read_text())
    assert result["mismatches"] == [] and result["pairs_compared_with_networkx"] >= 1


def test_bench_ged_times_every_pair_of_a_cluttered_scene(tmp_path, capsys):
    args = ["bench-ged", "--random-pairs", "0", "--clutter-scenes", "1", "--out", str(tmp_path)]
    assert main(args) == 0
    import json

    result = json.loads((tmp_path / "ged_benchmark.json").read_text())
    assert result["clutter_pairs"] > 16 and result["clutter_max_vertices"] >= 17
