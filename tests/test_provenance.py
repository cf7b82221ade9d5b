"""torchrl_novelty/app/provenance.py: what a run's summary says it ran with."""

import torchrl_novelty.app.provenance as provenance_module
from torchrl_novelty.app.provenance import LOADED_FROM, git_state, provenance


def test_the_commit_is_the_one_checked_out_when_the_process_loaded_the_code(monkeypatch):
    # a commit made while a long run trains does not become the commit of that run's summary
    monkeypatch.setattr(provenance_module, "git_state", lambda tree=None: ("f" * 40, True))
    record = provenance(threads=2)
    assert (record["commit"], record["dirty"]) == LOADED_FROM and record["threads"] == 2


def test_outside_a_work_tree_there_is_no_commit(tmp_path):
    assert git_state(tmp_path) == (None, None)
