from pathlib import Path

import numpy as np

from declutter.perception.data import generate, load_scene, scene_files


def test_generator_is_deterministic_and_resumes(scene_data, tmp_path):
    counts = generate(tmp_path, 1, seed=7, objects="train", workers=1)
    assert counts == {"done": 1, "skipped": 0, "rejected": 0}
    a, b = load_scene(scene_data / "scene_00000.npz"), load_scene(tmp_path / "scene_00000.npz")
    for k in ("start_rgb", "start_depth", "start_seg", "goal_seg", "start_yaw"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.names == b.names
    assert generate(tmp_path, 1, seed=7, workers=1)["skipped"] == 1
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_scene_contents(scene_data):
    files = scene_files(scene_data)
    assert len(files) == 2
    r = load_scene(files[1])  # the dense setting
    n = len(r.names)
    assert n >= 16
    assert r.start_seg.max() == n - 1 or r.start_seg.max() < n  # every label is an object index
    goal_ids = set(np.unique(r.goal_seg)) - {-1}
    assert goal_ids <= {i for i in range(n) if r.is_target[i]}
    assert np.isnan(r.goal_yaw[~r.is_target]).all()
    assert 0.3 < float(np.median(r.start_depth)) < 3.0


def test_bad_files(tmp_path):
    import pytest

    with pytest.raises(FileNotFoundError, match="no data folder"):
        scene_files(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no scene_"):
        scene_files(tmp_path)
    bad = tmp_path / "scene_00000.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable scene"):
        load_scene(bad)


def test_knocked_over_scenes_lay_objects_on_their_side_and_store_their_tilt(tmp_path):
    import pytest

    with pytest.raises(ValueError, match="topple"):
        generate(tmp_path, 1, topple=1.5)
    assert generate(tmp_path, 1, seed=7, objects="train", workers=1, topple=1.0)["done"] == 1
    r = load_scene(tmp_path / "scene_00000.npz")
    assert r.start_tilt.shape == (len(r.names),)
    assert (r.start_tilt > 45).any()  # some lie on their side (a flat one falls back flat)


def test_several_data_folders_read_as_one(scene_data, tmp_path):
    files = scene_files(f"{scene_data},{scene_data}")
    assert len(files) == 2 * len(scene_files(scene_data))
    assert scene_files(Path(f"{scene_data},{scene_data}")) == files  # as `train place` passes it
