import json
import os
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

import torchrl_novelty.app.rundir as rundir_module
from torchrl_novelty.app.checkpoint import load_checkpoint, save_checkpoint
from torchrl_novelty.app.rundir import (RunDirInUse, buffer_dir, buffer_dirs, cached_beside, continuation_problem,
                                        find_checkpoint, run_dir_lock, save_resumable)


def test_a_cache_beside_a_checkpoint_is_reused_only_for_that_very_file(tmp_path):
    checkpoint, cache = tmp_path / "winner.pt", tmp_path / "eval.json"
    measured = []

    def ask(reusable=lambda cached: True, measure=True):
        def measure_now():
            measured.append(1)
            return {"mean": float(len(measured))}
        return cached_beside(checkpoint, cache, "winner_sha256", reusable, measure_now if measure else None)

    assert ask() is None and not cache.exists()  # no checkpoint, no cache
    checkpoint.write_bytes(b"first run's winner")
    assert ask()["mean"] == 1.0 and ask()["mean"] == 1.0 and len(measured) == 1
    assert ask(reusable=lambda cached: False)["mean"] == 2.0  # the question changed: measured again
    checkpoint.write_bytes(b"a new run's winner")
    assert ask(measure=False) is None  # the cache is of the other file
    assert ask()["mean"] == 3.0
    cache.write_text(json.dumps({"mean": -1.0}))  # a cache that names no checkpoint is not this one's
    assert ask()["mean"] == 4.0
    checkpoint.unlink()
    assert ask(reusable=lambda cached: False)["mean"] == 4.0  # nothing to check it against: as it is


def test_missing_file_and_run_dir_lookup(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(FileNotFoundError, match="no winner.pt or last.pt"):
        find_checkpoint(tmp_path)
    save_checkpoint(tmp_path / "last.pt", {})
    assert find_checkpoint(tmp_path).name == "last.pt"
    save_checkpoint(tmp_path / "winner.pt", {})
    assert find_checkpoint(tmp_path).name == "winner.pt"


def _buffer(frames: int) -> TensorDictReplayBuffer:
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(8))
    if frames:
        buffer.extend(TensorDict({"x": torch.arange(frames)}, [frames]))
    return buffer


def _resumed_buffer(run_dir) -> TensorDictReplayBuffer:
    buffer = _buffer(0)
    buffer.loads(str(buffer_dir(run_dir, load_checkpoint(run_dir / "last.pt"))))
    return buffer


def test_a_save_cut_off_before_last_pt_leaves_the_previous_pair(tmp_path, monkeypatch):
    save_resumable(tmp_path, {"frames": 3}, _buffer(3))

    def killed_while_writing(path, payload):
        raise KeyboardInterrupt

    monkeypatch.setattr(rundir_module, "save_checkpoint", killed_while_writing)
    with pytest.raises(KeyboardInterrupt):
        save_resumable(tmp_path, {"frames": 5}, _buffer(5))  # its buffer is on disk, its last.pt is not
    assert len(buffer_dirs(tmp_path)) == 2
    assert load_checkpoint(tmp_path / "last.pt")["frames"] == 3 and _resumed_buffer(tmp_path).write_count == 3
    monkeypatch.undo()
    save_resumable(tmp_path, {"frames": 5}, _buffer(5))
    assert [path.name for path in buffer_dirs(tmp_path)] == [load_checkpoint(tmp_path / "last.pt")["buffer"]]
    assert _resumed_buffer(tmp_path).write_count == 5


def test_a_save_without_a_buffer_removes_the_old_ones(tmp_path):
    save_resumable(tmp_path, {}, _buffer(3))
    save_resumable(tmp_path, {}, None)
    assert buffer_dirs(tmp_path) == [] and buffer_dir(tmp_path, load_checkpoint(tmp_path / "last.pt")) is None


def test_the_buffer_dir_is_the_one_last_pt_names_while_it_is_there(tmp_path):
    save_checkpoint(tmp_path / "last.pt", {"kind": "training", "buffer": "buffer-abc"})
    assert buffer_dir(tmp_path, load_checkpoint(tmp_path / "last.pt")) is None
    (tmp_path / "buffer-abc").mkdir()
    (tmp_path / "buffer-old").mkdir()
    assert buffer_dir(tmp_path, load_checkpoint(tmp_path / "last.pt")) == tmp_path / "buffer-abc"
    save_checkpoint(tmp_path / "last.pt", {"kind": "training", "buffer": None})  # a solved run keeps none
    assert buffer_dir(tmp_path, load_checkpoint(tmp_path / "last.pt")) is None


@pytest.mark.parametrize("episode_end, keep_buffer, problem", [
    (300, True, None),
    (250, True, "stopped at frame 300, 50 frames into episode 4;"),
    (300, False, "kept no replay buffer"),
    (None, True, "stopped at frame 300, 300 frames into episode 4;"),  # a checkpoint from before the counter
])
def test_a_budget_stopped_run_continues_only_from_an_episode_end_with_its_buffer(tmp_path, episode_end, keep_buffer,
                                                                                 problem):
    progress = {"episode": 3, "frames": 300}
    if episode_end is not None:
        progress["episode_end_frame"] = episode_end
    save_resumable(tmp_path, {"progress": progress}, _buffer(3) if keep_buffer else None)
    found = continuation_problem(tmp_path, load_checkpoint(tmp_path / "last.pt"))
    assert found is None if problem is None else found.startswith(problem)


def test_a_run_dir_is_held_by_one_process_at_a_time_and_freed_on_exit(tmp_path):
    with run_dir_lock(tmp_path):
        assert (tmp_path / ".lock").read_text().strip() == str(os.getpid())
        code = f"from torchrl_novelty.app.rundir import run_dir_lock\nwith run_dir_lock({str(tmp_path)!r}): pass"
        other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert other.returncode == 1 and f"is in use by another run (pid {os.getpid()})" in other.stderr
        with pytest.raises(RunDirInUse, match="give each run its own hydra.run.dir"), run_dir_lock(tmp_path):
            pass
    with run_dir_lock(tmp_path):  # released
        pass


@pytest.mark.parametrize("continuing, left", [(False, set()), (True, {"best.pt", "greedy_eval.csv"})])
def test_a_fresh_run_discards_the_earlier_runs_evaluations_during_training(tmp_path, continuing, left):
    from torchrl_novelty.app.rundir import BEST_FILE, GREEDY_EVAL_FILE, discard_earlier_outputs

    for name in (BEST_FILE, GREEDY_EVAL_FILE):
        (tmp_path / name).write_text("the earlier run's")
    discard_earlier_outputs(tmp_path, continuing=continuing)  # a continuation's evaluator trims them itself
    assert {path.name for path in tmp_path.iterdir()} == left
