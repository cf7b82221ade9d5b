import pytest
import torch

from torchrl_novelty.checkpoint import CheckpointError, find_checkpoint, load_checkpoint, save_checkpoint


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


def test_missing_file_and_run_dir_lookup(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(FileNotFoundError, match="no winner.pt or last.pt"):
        find_checkpoint(tmp_path)
    save_checkpoint(tmp_path / "last.pt", {})
    assert find_checkpoint(tmp_path).name == "last.pt"
    save_checkpoint(tmp_path / "winner.pt", {})
    assert find_checkpoint(tmp_path).name == "winner.pt"
