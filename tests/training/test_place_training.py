import torch

from declutter.policies.place import PlaceConfig, PlaceNet
from declutter.training.checkpoint import load_checkpoint
from declutter.training.place import PlaceTrainConfig, make_example, train_place

TINY = PlaceConfig(features=4, widths=(4, 8), crop=21, inference_rotations=8)


def _weights(folder):
    tensors, _ = load_checkpoint(folder)
    return {k: v for k, v in tensors.items() if k.startswith("model.")}


def test_place_trains_and_resumes_exactly(scene_data, tmp_path):
    tc = PlaceTrainConfig(iterations=4, checkpoint_every=1, validate_every=2, val_examples=2, threads=1)
    train_place(scene_data, tmp_path / "a", tc, TINY, progress=False)
    train_place(scene_data, tmp_path / "b", tc, TINY, progress=False, stop_after=2)
    assert not (tmp_path / "b" / "model").exists()
    train_place(scene_data, tmp_path / "b", tc, TINY, progress=False)
    a, b = _weights(tmp_path / "a" / "checkpoint"), _weights(tmp_path / "b" / "checkpoint")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert PlaceNet.from_pretrained(tmp_path / "a" / "model").config == TINY
    assert (tmp_path / "a" / "curves.png").is_file()


def test_place_labels_land_inside_the_grid(scene_data):
    import numpy as np

    files = sorted(scene_data.glob("scene_*.npz"))
    tc = PlaceTrainConfig(noise=False, target_fraction=1.0)
    seen = 0
    for i in range(6):
        ex = make_example(files[i % len(files)], TINY, tc, np.random.default_rng(i))
        if ex is None:
            continue
        assert ex.current.shape == (1, 5, 128, 128) and ex.goal.shape == (1, 4, 128, 128)
        assert ex.current[0, 4, ex.row, ex.col] > 0  # the grasp cell is on the object
        if ex.target:
            seen += 1
            assert 0 <= ex.label_row < 128 and 0 <= ex.label_col < 128
    assert seen
