"""benchmarks/tools/reproduce.py: which command each run dir gets (no training here)."""

import json
import os
import signal
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser

from benchmarks.tools import reproduce as reproduce_script
from torchrl_novelty.app.checkpoint import save_checkpoint


class FakeProcess:
    """Stands in for a ``run.py`` process: writes the summary a run leaves; ``blocking`` ones end on SIGTERM."""

    def __init__(self, command, blocking=False, returncode=0):
        self.command, self.signals, self.returncode = command, [], returncode
        (run_dir,) = [arg for arg in command if arg.startswith("hydra.run.dir=")]
        self.run_dir = Path(OverridesParser.create().parse_override(run_dir).value())
        self._ended = threading.Event()
        if not blocking:
            self._ended.set()

    def send_signal(self, signum):
        self.signals.append(signum)
        self._ended.set()

    def communicate(self):
        self._ended.wait(timeout=10)
        if self.returncode != 0:
            return "", "Traceback (most recent call last):\nKeyboardInterrupt\n"
        stop_reason = "interrupted" if self.signals else "solved"
        summary = {"stop_reason": stop_reason, "episodes": 3, "frames": 300, "wall_time": 1.0}
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "summary.json").write_text(json.dumps(summary))
        return "", ""


@pytest.fixture
def reproduce(tmp_path, monkeypatch):
    module = reproduce_script
    monkeypatch.setattr(module, "ROOT", tmp_path)
    monkeypatch.setattr(module, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(module, "TABLES", tmp_path / "paper_tables.md")
    monkeypatch.setattr(module, "POLL_S", 0.01)
    monkeypatch.setattr(module, "write_report", lambda *args, **kwargs: None)
    # the fakes' state, on the module for the tests to read and set; gone after each test
    for name, value in (("started", []), ("blocking", False), ("returncode", 0)):
        monkeypatch.setattr(module, name, value, raising=False)

    def fake_popen(command, **kwargs):
        module.started.append(FakeProcess(command, module.blocking, module.returncode))
        return module.started[-1]

    monkeypatch.setattr(module.subprocess, "Popen", fake_popen)
    monkeypatch.setattr(module, "processes", module.RunProcesses(module.StopRequest()), raising=False)
    return module


def test_a_new_run_gets_its_cell_and_seed(reproduce, tmp_path):
    message = reproduce._run(reproduce.processes, "acrobot", "intrinsic", "update", "rnd", 3, ["budget.max_frames=100"], "window")
    command = reproduce.started[-1].command
    assert {"env=acrobot", "reward=intrinsic", "timing=update", "novelty=rnd", "seed=3",
            "budget.max_frames=100"} <= set(command)
    assert f"hydra.run.dir={tmp_path / 'runs' / 'acrobot-intrinsic-update-rnd-window' / 'seed3'}" in command
    assert message.endswith("solved after 3 episodes, 300 frames, 1 s")


def test_a_tag_with_hydra_syntax_names_the_run_dir_hydra_reads(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "acrobot-intrinsic-update-lr=1e-3,tau=0.1" / "seed0"
    (run_dir / "buffer").mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"")
    reproduce._run(reproduce.processes, "acrobot", "intrinsic", "update", "autoencoder", 0, [], "lr=1e-3,tau=0.1")
    parsed = OverridesParser.create().parse_overrides(reproduce.started[-1].command[2:])
    assert {item.key_or_group: item.value() for item in parsed}["resume"] == str(run_dir)  # it was a parse error
    assert reproduce.started[-1].run_dir == run_dir


@pytest.mark.parametrize("timing, novelty", [("update", "autoencoder"), ("stored", "rnd")])
def test_the_extrinsic_baseline_gets_one_cell_named_for_the_default_timing_and_detector(reproduce, monkeypatch,
                                                                                       timing, novelty):
    cells = []
    monkeypatch.setattr(reproduce, "_run_all", lambda found, args: cells.extend(found))
    if timing != "update":  # as if conf/config.yaml's defaults list said so
        monkeypatch.setattr(reproduce, "default_choices", lambda: {"timing": timing, "novelty": novelty})
    reproduce.main(["--env", "acrobot", "--reward", "extrinsic", "intrinsic", "--timing", "stored", "update",
                    "--novelty", "autoencoder", "rnd", "--seeds", "0"])
    assert sorted(cell for cell in cells if cell[1] == "extrinsic") == [("acrobot", "extrinsic", timing, novelty, 0)]
    assert len(cells) == 5


def test_an_interrupted_run_resumes_and_keeps_its_first_overrides(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "acrobot-intrinsic-update" / "seed0"
    (run_dir / "buffer").mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"")
    reproduce._run(reproduce.processes, "acrobot", "intrinsic", "update", "autoencoder", 0, [], None)
    command = reproduce.started[-1].command
    assert f"resume={run_dir}" in command
    assert "hydra.output_subdir=null" in command  # else Hydra overwrites .hydra/overrides.yaml with resume=...
    assert not any(arg.startswith("env=") for arg in command)


def test_a_finished_run_is_skipped(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "acrobot-intrinsic-update" / "seed1"
    run_dir.mkdir(parents=True)
    (run_dir / "summary.json").write_text(json.dumps({"stop_reason": "max_frames"}))
    assert reproduce._run(reproduce.processes, "acrobot", "intrinsic", "update", "autoencoder", 1, [], None).endswith("already done")
    assert reproduce.started == []


def test_the_report_gets_the_greedy_episodes_and_the_curves(reproduce, monkeypatch):
    calls = []
    monkeypatch.setattr(reproduce, "write_report", lambda *args, **kwargs: calls.append((args, kwargs)))
    assert reproduce.main(["--report-only", "--evaluate", "7"]) == 0
    assert calls == [(([reproduce.RUNS], reproduce.TABLES), {"evaluate_episodes": 7, "curves": reproduce.FIGURES})]


def test_overrides_that_change_the_runs_need_a_tag(reproduce, capsys):
    with pytest.raises(SystemExit):
        reproduce.main(["--env", "acrobot", "--seeds", "0", "agent.lr=1e-3"])
    assert "give them a --tag" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--seeds", "a"], "argument --seeds: 'a' in 'a' is not a seed or a range first-last"),
    (["--seeds", "0,5-3"], "argument --seeds: '5-3' in '0,5-3' is not a seed or a range"),
    (["--seeds", "5-"], "argument --seeds: '5-' in '5-' is not a seed or a range"),
    (["--jobs", "0"], "argument --jobs: must be an integer >= 1; got '0'"),
])
def test_bad_seeds_or_jobs_are_a_usage_error_naming_them(reproduce, capsys, args, message):
    with pytest.raises(SystemExit):
        reproduce.main(["--env", "acrobot", *args])
    assert message in capsys.readouterr().err
    assert reproduce.started == []


def test_seed_lists_and_ranges(reproduce):
    assert reproduce._seeds("0,3,5-7") == [0, 3, 5, 6, 7] and reproduce._seeds("4") == [4]


def _stopped_by_its_cap(tmp_path, buffer=True, last_episode_end=150000):
    run_dir = tmp_path / "runs" / "mountaincar-intrinsic-stored" / "seed2"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text("budget:\n  max_episodes: 2000\n  max_frames: 150000\n")
    (run_dir / "summary.json").write_text(json.dumps({"stop_reason": "max_frames", "episodes": 750, "frames": 150000}))
    progress = {"episode": 750, "frames": 150000, "episode_end_frame": last_episode_end}
    save_checkpoint(run_dir / "last.pt", {"kind": "training", "progress": progress, "buffer": "buffer"})
    if buffer:
        (run_dir / "buffer").mkdir()
    return run_dir


@pytest.mark.parametrize("budget, continues", [(["budget.max_frames=400000"], True), (["budget.max_frames=null"], True),
                                               (["budget.max_frames=150000"], False), ([], False),
                                               (["budget.max_episodes=750"], False)])
def test_a_run_its_cap_stopped_continues_only_under_a_larger_budget(reproduce, tmp_path, budget, continues):
    run_dir = _stopped_by_its_cap(tmp_path)
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None)
    if continues:
        assert reproduce.started[-1].command[2:2 + 2 + len(budget)] == [f"resume={run_dir}", "hydra.output_subdir=null", *budget]
    else:
        assert message.endswith("already done") and reproduce.started == []


def test_a_run_its_cap_stopped_without_a_buffer_waits_for_rerun_capped(reproduce, tmp_path):
    run_dir = _stopped_by_its_cap(tmp_path, buffer=False)
    budget = ["budget.max_frames=400000"]
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None)
    assert "cannot continue: it kept no replay buffer" in message and "--rerun-capped starts it afresh" in message
    assert reproduce.started == [] and (run_dir / "summary.json").is_file()


@pytest.mark.parametrize("last", [None, b"not a checkpoint"])
def test_a_run_its_cap_stopped_without_a_readable_last_pt_waits_for_rerun_capped(reproduce, tmp_path, last):
    run_dir = _stopped_by_its_cap(tmp_path)
    if last is None:
        (run_dir / "last.pt").unlink()
    else:
        (run_dir / "last.pt").write_bytes(last)
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2,
                             ["budget.max_frames=400000"], None)
    expected = "it has no last.pt to resume from" if last is None else "it has a last.pt it cannot resume from"
    assert expected in message and reproduce.started == []


def test_a_run_its_cap_stopped_in_the_middle_of_an_episode_waits_for_rerun_capped(reproduce, tmp_path):
    _stopped_by_its_cap(tmp_path, last_episode_end=149_850)  # train refuses to continue such a run
    budget = ["budget.max_frames=400000"]
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None)
    assert "cannot continue: it stopped at frame 150000, 150 frames into episode 751" in message
    assert "--rerun-capped starts it afresh" in message and reproduce.started == []
    reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None,
                   rerun_capped=True)
    assert not any(arg.startswith("resume=") for arg in reproduce.started[-1].command)


@pytest.mark.parametrize("budget, starts", [(["budget.max_frames=400000"], True), (["budget.max_frames=150000"], False),
                                            ([], False)])
def test_rerun_capped_starts_a_capped_run_afresh_only_under_a_larger_budget(reproduce, tmp_path, budget, starts):
    run_dir = _stopped_by_its_cap(tmp_path, buffer=False)
    (run_dir / "metrics.csv").write_text("episode,score\n1,-200\n")
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, budget, None, rerun_capped=True)
    if starts:
        command = reproduce.started[-1].command
        assert {"env=mountaincar", "timing=stored", "seed=2", *budget} <= set(command)
        assert not any(arg.startswith("resume=") for arg in command)
        assert not (run_dir / "metrics.csv").exists()  # the capped run's files went, not mixed into the new run's
        assert message.endswith("solved after 3 episodes, 300 frames, 1 s")
    else:
        assert message.endswith("already done") and reproduce.started == []
        assert (run_dir / "metrics.csv").is_file()


def test_rerun_capped_still_resumes_a_run_with_its_buffer(reproduce, tmp_path):
    run_dir = _stopped_by_its_cap(tmp_path)
    reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2, ["budget.max_frames=400000"], None,
                   rerun_capped=True)
    assert f"resume={run_dir}" in reproduce.started[-1].command and (run_dir / "last.pt").is_file()


def test_an_interrupted_run_resumes_under_the_budget_given(reproduce, tmp_path):
    run_dir = tmp_path / "runs" / "mountaincar-intrinsic-stored" / "seed1"
    (run_dir / "buffer").mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"")
    reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 1, ["budget.max_frames=150000"], None)
    assert reproduce.started[-1].command[2:5] == [f"resume={run_dir}", "hydra.output_subdir=null", "budget.max_frames=150000"]


def test_a_stop_request_starts_no_run_and_keeps_a_capped_runs_files(reproduce, tmp_path):
    run_dir = _stopped_by_its_cap(tmp_path, buffer=False)
    reproduce.processes.stop()
    message = reproduce._run(reproduce.processes, "mountaincar", "intrinsic", "stored", "autoencoder", 2,
                             ["budget.max_frames=400000"], None, rerun_capped=True)
    assert message.endswith("not started (stop requested)")
    assert reproduce.started == [] and (run_dir / "summary.json").is_file()


def test_sigterm_stops_the_runs_in_flight_with_one_sigterm_and_starts_no_more(reproduce, monkeypatch):
    reproduce.blocking = True
    popen = reproduce.subprocess.Popen

    def popen_then_sigterm(command, **kwargs):
        process = popen(command, **kwargs)
        if len(reproduce.started) == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # as `kill <pid of reproduce.py>` while seed 0 runs
        return process

    monkeypatch.setattr(reproduce.subprocess, "Popen", popen_then_sigterm)
    assert reproduce.main(["--env", "acrobot", "--timing", "update", "--seeds", "0-1", "--jobs", "1"]) == 0
    assert [process.run_dir.name for process in reproduce.started] == ["seed0"]
    assert reproduce.started[0].signals == [signal.SIGTERM]


def _signal_and_wait(signum):
    """Sends ``signum`` to this process and waits until reproduce.py's stop request (main thread) has it."""
    stop_request = signal.getsignal(signum).__self__
    os.kill(os.getpid(), signum)
    deadline = time.monotonic() + 10
    while not stop_request.requested and time.monotonic() < deadline:
        time.sleep(0.01)


def test_a_run_that_the_same_sigterm_ends_first_starts_no_next_one(reproduce, monkeypatch):
    # `kill -TERM -<group>` (or Slurm) signals the runs too: seed 0 may end before the main thread looks again
    monkeypatch.setattr(reproduce, "POLL_S", 30.0)
    popen = reproduce.subprocess.Popen

    def popen_then_sigterm(command, **kwargs):
        if not reproduce.started:
            _signal_and_wait(signal.SIGTERM)
        return popen(command, **kwargs)  # seed 0 ends at once, as a run that got the signal too

    monkeypatch.setattr(reproduce.subprocess, "Popen", popen_then_sigterm)
    assert reproduce.main(["--env", "acrobot", "--timing", "update", "--seeds", "0-1", "--jobs", "1"]) == 0
    assert [process.run_dir.name for process in reproduce.started] == ["seed0"]


def test_a_second_ctrl_c_exits_130_without_a_report(reproduce, monkeypatch):
    monkeypatch.setattr(reproduce, "POLL_S", 30.0)
    reports = []
    monkeypatch.setattr(reproduce, "write_report", lambda *args, **kwargs: reports.append(args))
    popen = reproduce.subprocess.Popen

    def popen_then_ctrl_c_twice(command, **kwargs):
        if not reproduce.started:
            _signal_and_wait(signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return popen(command, **kwargs)

    monkeypatch.setattr(reproduce.subprocess, "Popen", popen_then_ctrl_c_twice)
    assert reproduce.main(["--env", "acrobot", "--timing", "update", "--seeds", "0-1", "--jobs", "1"]) == 130
    assert [process.run_dir.name for process in reproduce.started] == ["seed0"] and reports == []


def test_stop_after_stops_the_runs_in_flight_once_its_minutes_are_up(reproduce, monkeypatch):
    reproduce.blocking = True
    clock = SimpleNamespace(monotonic=lambda: 600.0 if reproduce.started else 0.0)  # 10 min pass once seed 0 runs
    monkeypatch.setattr(reproduce, "time", clock)
    argv = ["--env", "acrobot", "--timing", "update", "--seeds", "0-1", "--jobs", "1", "--stop-after", "5"]
    assert reproduce.main(argv) == 0
    assert [process.run_dir.name for process in reproduce.started] == ["seed0"]
    assert reproduce.started[0].signals == [signal.SIGTERM]


@pytest.mark.parametrize("stopping, outcome", [(False, "FAILED"), (True, "stopped while starting, without a checkpoint")])
def test_a_run_that_exits_with_an_error_is_reported_with_its_exit_code(reproduce, monkeypatch, stopping, outcome):
    reproduce.returncode = 1  # as a run.py that a Ctrl-C reached before it had installed its handler
    popen = reproduce.subprocess.Popen

    def popen_then_stop(command, **kwargs):
        reproduce.processes.stopped = stopping  # a stop request right after the start
        return popen(command, **kwargs)

    monkeypatch.setattr(reproduce.subprocess, "Popen", popen_then_stop)
    message = reproduce._run(reproduce.processes, "acrobot", "intrinsic", "update", "autoencoder", 0, [], None)
    assert message.endswith(f"{outcome} (exit code 1: ['KeyboardInterrupt'])")


def test_the_extrinsic_baseline_gets_no_timing_nor_detector_and_one_cell(reproduce, tmp_path):
    assert reproduce.main(["--env", "acrobot", "--reward", "extrinsic", "intrinsic", "--timing", "update", "stored",
                           "--novelty", "autoencoder", "rnd", "--seeds", "0", "--jobs", "1"]) == 0
    commands = [process.command for process in reproduce.started]
    assert len(commands) == 5  # extrinsic once; intrinsic with each timing and detector
    (extrinsic,) = [command for command in commands if "reward=extrinsic" in command]
    assert not any(arg.startswith(("novelty=", "timing=")) for arg in extrinsic)  # run.py would warn of them
    assert f"hydra.run.dir={tmp_path / 'runs' / 'acrobot-extrinsic-update' / 'seed0'}" in extrinsic
    assert {"novelty=rnd", "timing=stored"} <= {arg for command in commands for arg in command}
