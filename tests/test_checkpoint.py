import pytest
import torch

from torchrl_novelty.app.checkpoint import FORMAT, CheckpointError, load_checkpoint, save_checkpoint


def test_round_trip_with_weights_only(tmp_path):
    path = save_checkpoint(tmp_path / "sub" / "c.pt", {"kind": "policy", "w": torch.arange(3)})
    assert not (tmp_path / "sub" / "c.pt.tmp").exists()
    assert torch.equal(torch.load(path, weights_only=True)["w"], torch.arange(3))
    assert load_checkpoint(path)["kind"] == "policy"


def test_corrupt_file_is_explained(tmp_path):
    (tmp_path / "c.pt").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="is not a readable checkpoint"):
        load_checkpoint(tmp_path / "c.pt")


def test_foreign_file_is_explained(tmp_path):
    torch.save({"state_dict": {}}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="is not a torchrl_novelty checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


def test_a_checkpoint_of_another_format_version_names_both_versions(tmp_path):
    path = tmp_path / "last.pt"
    torch.save({"format": "torchrl_novelty.checkpoint/1", "kind": "training"}, path)
    with pytest.raises(CheckpointError, match=rf"format 'torchrl_novelty.checkpoint/1', this one reads '{FORMAT}'"):
        load_checkpoint(path)
