from declutter.evaluation.failures import census, census_markdown, where


def _obj(target, **kw):
    return {
        "object": "x",
        "target": target,
        "lost": False,
        "in_workspace": True,
        "in_bin": False,
        "height_m": 0.03,
    } | kw


def test_where_an_unfinished_object_ended():
    assert where(_obj(True, in_bin=True, in_workspace=False)) == "in the bin"
    assert where(_obj(True, height_m=0.31)) == "in the hand"
    assert where(_obj(True, lost=True, in_workspace=False, height_m=-3.0)) == "off the table"
    assert where(_obj(True, in_workspace=False)) == "off the workspace"  # written before xy_m
    assert where(_obj(True, in_workspace=False, xy_m=[0.45, 0.27])) == "off the workspace"
    assert where(_obj(False, in_workspace=False, xy_m=[0.80, 0.32])) == "out of reach"
    assert where(_obj(False)) == "on the workspace"


def test_the_census_counts_failed_episodes_only():
    records = [
        {"episode": 0, "completed": True, "failure": None, "unfinished": []},
        {"episode": 1, "completed": False, "failure": "step_budget", "unfinished": [_obj(True), _obj(False)]},
        {"episode": 2, "completed": False, "failure": "nothing left to do", "unfinished": [_obj(True, in_bin=True)]},
        {"episode": 3, "completed": False, "failure": "physics_blow_up", "unfinished": [_obj(True, height_m=0.4)]},
    ]
    c = census(records)
    assert c["episodes"] == 4 and c["failed"] == 3 and c["failed_episodes"] == [1, 2, 3]
    assert c["reasons"] == {"step_budget": 1, "nothing left to do": 1, "other": 1}
    assert c["targets"]["on the workspace"] == 1 and c["targets"]["in the bin"] == 1
    assert c["targets"]["in the hand"] == 1 and sum(c["targets"].values()) == 3
    assert c["non_targets"]["on the workspace"] == 1 and sum(c["non_targets"].values()) == 1
    table = census_markdown([("rot", c)])
    assert "| rot | 4 | 3 | 1 | 1 | 1 | 1 / 1 / 0 / 0 / 0 / 1 | 0 / 0 / 0 / 0 / 0 / 1 |" in table
