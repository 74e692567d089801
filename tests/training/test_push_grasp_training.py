import pytest
import torch

from declutter.policies.push_grasp import PushGraspConfig, PushGraspNet
from declutter.training.checkpoint import load_checkpoint
from declutter.training.push_grasp import PushGraspTrainConfig, PushGraspTrainer, train_push_grasp

TINY = PushGraspConfig(trunk="tiny", width=8, head_width=8)
CFG = PushGraspTrainConfig(
    iterations=6, dense_fraction=0.0, actions_per_pile=2, checkpoint_every=1, log_every=2, replay_capacity=8
)


def _weights(folder):
    tensors, _ = load_checkpoint(folder)
    return {k: v for k, v in tensors.items() if k.startswith(("model.", "replay."))}


def test_push_grasp_trains_and_resumes_exactly_after_a_kill(tmp_path):
    result = train_push_grasp(tmp_path / "a", CFG, TINY, progress=False)
    assert result["iterations"] == 6
    assert train_push_grasp(tmp_path / "b", CFG, TINY, progress=False, stop_after=5) is None
    _, meta = load_checkpoint(tmp_path / "b" / "checkpoint")
    assert 0 < meta["iteration"] < 6  # the kill lost the iterations after the last checkpoint
    train_push_grasp(tmp_path / "b", CFG, TINY, resume=True, progress=False)
    a, b = _weights(tmp_path / "a" / "checkpoint"), _weights(tmp_path / "b" / "checkpoint")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert (tmp_path / "a" / "log.csv").read_text().count("\n") >= 3
    assert (tmp_path / "a" / "curves.png").is_file()
    net = PushGraspNet.from_pretrained(tmp_path / "a" / "model")
    assert net.config == TINY


def test_an_interrupted_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    trainer = PushGraspTrainer(tmp_path, CFG, TINY, resume=False)
    trainer.save()
    before = (tmp_path / "checkpoint" / "model.safetensors").read_bytes()
    import declutter.training.checkpoint as ckpt

    def torn_write(tensors, path):
        with open(path, "wb") as f:
            f.write(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(ckpt, "save_file", torn_write)
    trainer.iteration = 3
    with pytest.raises(KeyboardInterrupt):
        trainer.save()
    assert (tmp_path / "checkpoint" / "model.safetensors").read_bytes() == before
    assert not list((tmp_path / "checkpoint").glob(".*tmp"))
    resumed = PushGraspTrainer(tmp_path, CFG, TINY, resume=True)
    assert resumed.iteration == 0
