import math

from conftest import run_summary, write_run
from torchrl_novelty.app.rundir import saved_overrides
from torchrl_novelty.analysis.runs import collect_runs, group_name, group_runs

SOLVED = run_summary(True, 10, 100, -100.0)


def _groups(root):
    """The groups of the runs under ``root`` as ``{label: [run dir names]}``."""
    return {key[3]: sorted(record.path.name for record in runs)
            for key, runs in group_runs(collect_runs([root])).items()}


def test_collect_runs_reads_every_run_dir_and_skips_hydras_own(tmp_path):
    write_run(tmp_path, "a", summary=SOLVED, overrides=["seed=0"])
    write_run(tmp_path / "sweep", "b", {"seed": 1})
    (tmp_path / "a" / ".hydra").mkdir()
    (tmp_path / "a" / ".hydra" / "config.yaml").write_text("seed: 0\n")
    records = collect_runs([tmp_path])
    assert [(record.name.split("/")[-1], record.finished) for record in records] == [("a", True), ("b", False)]
    assert records[1].name == "sweep/b"
    assert records[0].choices == {"seed": "0"} and records[1].summary is None


def test_the_overrides_are_the_runs_own_file_not_hydras_which_a_later_launch_rewrites(tmp_path):
    path = write_run(tmp_path, "a", summary=SOLVED, overrides=["seed=0"])
    (path / ".hydra").mkdir()
    (path / ".hydra" / "overrides.yaml").write_text("- +experiment=paper\n- seed=7\n")  # a refused launch's
    assert saved_overrides(path) == ["seed=0"] and collect_runs([tmp_path])[0].choices == {"seed": "0"}
    assert saved_overrides(tmp_path / "none") == []


def test_runs_split_by_the_overrides_that_differ(tmp_path):
    for name, lr, seed in [("a", 1e-3, 0), ("b", 1e-3, 1), ("c", 3e-4, 0)]:
        write_run(tmp_path, name, {"seed": seed, "agent": {"lr": lr}}, SOLVED,
                  overrides=["env=mountaincar", f"agent.lr={lr}", f"seed={seed}", "logger.progress=false"])
    assert _groups(tmp_path) == {"agent.lr=0.001": ["a", "b"], "": ["c"]}  # 3e-4: the default


def test_a_key_left_at_its_default_groups_with_the_same_value_given_explicitly(tmp_path):
    for name, seed, overrides in [("a", 0, ["agent.lr=3e-4"]), ("b", 1, ["seed=1"])]:
        write_run(tmp_path, name, {"seed": seed, "agent": {"lr": 3e-4}}, SOLVED, overrides)
    assert _groups(tmp_path) == {"": ["a", "b"]}


def test_a_number_given_as_an_int_groups_with_the_same_float(tmp_path):
    for seed, beta in enumerate([1.0, 1, 1, 0.5]):
        write_run(tmp_path, str(seed), {"seed": seed, "reward": {"mode": "sum", "beta": beta}}, SOLVED,
                  ["reward=sum", f"seed={seed}"] + ([] if seed == 0 else [f"reward.beta={beta}"]))
    assert _groups(tmp_path) == {"": ["0", "1", "2"], "reward.beta=0.5": ["3"]}


def test_a_runs_budget_reads_uncapped_frames_as_inf_and_a_config_without_one_as_the_apps_defaults(tmp_path):
    write_run(tmp_path, "capped", {"budget": {"max_episodes": 500, "max_frames": 100_000}})
    write_run(tmp_path, "uncapped", {"seed": 1, "budget": {"max_episodes": 500, "max_frames": None}})
    write_run(tmp_path, "bare", {"seed": 2})
    budgets = {record.path.name: record.budget for record in collect_runs([tmp_path])}
    assert budgets == {"capped": (500, 100_000), "uncapped": (500, math.inf), "bare": (2000, math.inf)}


def test_a_key_older_runs_lack_reads_as_todays_default(tmp_path):
    for seed, (name, precision) in enumerate([("old", None), ("new", "fp32"), ("bf16", "bf16")]):
        write_run(tmp_path, name, {"seed": seed, **({} if precision is None else {"perf": {"precision": precision}})}, SOLVED,
                  ["env=mountaincar"] + ([f"perf.precision={precision}"] if precision else []))
    assert _groups(tmp_path) == {"": ["new", "old"], "perf.precision=bf16": ["bf16"]}  # fp32: the default


def test_a_group_merged_into_the_root_splits_by_its_choice(tmp_path):
    write_run(tmp_path, "a", summary=SOLVED, overrides=["seed=0"])
    write_run(tmp_path, "b", summary=SOLVED, overrides=["+experiment=paper", "seed=0"])
    assert _groups(tmp_path) == {"": ["a"], "experiment=paper": ["b"]}


def test_a_run_resumed_by_hand_keeps_its_group_though_its_overrides_name_only_resume(tmp_path):
    for name, seed, threshold, overrides in [("a", 0, -100, ["env=acrobot", "seed=0"]),
                                             ("b", 1, -100, ["resume=/somewhere/b"]),
                                             ("c", 2, -92, ["env=acrobot", "env.threshold=-92"])]:
        write_run(tmp_path, name, {"seed": seed, "env": {"name": "acrobot", "id": "Acrobot-v1", "threshold": threshold}},
                  SOLVED, overrides)
    # b's threshold is compared with Acrobot's default (-100), not MountainCar's (-110)
    assert _groups(tmp_path) == {"": ["a", "b"], "env.threshold=-92": ["c"]}


def test_labels_show_only_what_differs_from_the_defaults_of_the_runs_groups(tmp_path):
    for name, detector, window in [("ae", "autoencoder", None), ("rnd", "rnd", 25600), ("rnd_all", "rnd", None)]:
        write_run(tmp_path, name, {"novelty": {"name": detector, "stats_window": window}}, SOLVED,
                  [f"novelty={detector}"] + (["novelty.stats_window=null"] if name == "rnd_all" else []))
    # rnd forgets by default (stats_window=25600), the autoencoder does not
    assert _groups(tmp_path) == {"": ["ae"], "novelty=rnd": ["rnd"], "novelty=rnd, novelty.stats_window=None": ["rnd_all"]}


def test_groups_split_by_env_reward_and_timing_and_name_themselves_in_one_line(tmp_path):
    write_run(tmp_path, "a", summary=SOLVED)
    write_run(tmp_path, "b", {"timing": {"name": "stored"}}, SOLVED)
    write_run(tmp_path, "c", {"env": {"id": "Acrobot-v1"}, "reward": {"mode": "sum"}})
    keys = sorted(group_runs(collect_runs([tmp_path])))
    assert keys == [("Acrobot-v1", "sum", "update", ""), ("MountainCar-v0", "intrinsic", "stored", ""),
                    ("MountainCar-v0", "intrinsic", "update", "")]
    assert group_name(("MountainCar-v0", "intrinsic", "update", "agent.lr=0.001")) == \
        "MountainCar-v0 intrinsic update agent.lr=0.001"
    assert group_name(keys[0]) == "Acrobot-v1 sum update"


def test_a_seed_run_twice_in_a_group_counts_once_keeping_the_finished_run(tmp_path, caplog):
    write_run(tmp_path / "sweep1", "0", {"seed": 3}, run_summary(False, 5, 50, stop="interrupted"))
    write_run(tmp_path / "sweep2", "0", {"seed": 3}, SOLVED)
    write_run(tmp_path / "sweep3", "0", {"seed": 3})
    write_run(tmp_path / "sweep3", "1", {"seed": 4}, SOLVED)
    (runs,) = group_runs(collect_runs([tmp_path])).values()
    assert sorted(record.name for record in runs) == ["sweep2/0", "sweep3/1"]
    assert "2 runs repeat a seed" in caplog.text and "sweep1/0 (seed 3; kept sweep2/0)" in caplog.text


def test_of_two_unfinished_runs_of_a_seed_the_one_furthest_along_counts(tmp_path):
    write_run(tmp_path / "a", "0", {"seed": 3}, run_summary(False, 9, 900, stop="interrupted"))
    write_run(tmp_path / "b", "0", {"seed": 3}, run_summary(False, 5, 500, stop="interrupted"))
    (runs,) = group_runs(collect_runs([tmp_path])).values()
    assert [record.name for record in runs] == ["a/0"]
