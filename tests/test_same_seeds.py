"""benchmarks/studies/same_seeds.py: cells compared seed by seed against the defaults."""

import pytest

from benchmarks.studies import same_seeds
from conftest import run_summary, write_run


def test_the_sign_test_is_exact_and_two_sided():
    assert same_seeds.sign_test(0, 0) == 1.0
    assert same_seeds.sign_test(0, 6) == pytest.approx(2 / 64)
    assert same_seeds.sign_test(6, 0) == same_seeds.sign_test(0, 6)
    assert same_seeds.sign_test(1, 4) == pytest.approx(2 * 6 / 32)


def _run(root, cell, seed, episodes, window=None, max_frames=None):
    """A finished MountainCar run; ``episodes=None``: unsolved after 2000 episodes; ``"running"``: no summary."""
    config = {"seed": seed, "novelty": {"stats_window": window},
              "budget": {"max_episodes": 2000, "max_frames": max_frames}}
    overrides = [f"seed={seed}"] + ([f"novelty.stats_window={window}"] if window else [])
    summary = None if episodes == "running" else (
        run_summary(True, episodes, 200 * episodes, -100.0) if episodes else run_summary(False, 2000, 400000))
    write_run(root, f"{cell}/seed{seed}", config, summary, overrides)


def test_cells_are_paired_with_the_defaults_on_the_seeds_both_finished(tmp_path):
    for seed, episodes in enumerate([100, 200, None, None, 300, 50]):
        _run(tmp_path, "defaults", seed, episodes)
    for seed, episodes in enumerate([50, None, 40, None, 150, "running"]):
        _run(tmp_path, "window", seed, episodes, window=25600)
    out = tmp_path / "same_seeds.md"
    assert same_seeds.main([str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    assert "| seed | defaults | novelty.stats_window=25600 |" in text
    assert "| 1 | 200 | – |" in text and "| 5 | 50 | … |" in text
    # seeds 0-4: both solve 0 and 4 (ratios 0.5, 0.5), only the defaults 1, only the window 2, neither 3
    assert "| novelty.stats_window=25600 | 2000 ep | 5 | 2 | 1 | 1 | 1 | 1 | 0.50 |" in text


def test_each_pair_is_judged_within_the_smaller_budget(tmp_path):
    for seed in range(5):  # the defaults solve at 60k frames, past the window runs' 20k cap, which they miss
        _run(tmp_path, "defaults", seed, 300)
        _run(tmp_path, "window", seed, None if seed else 50, window=25600, max_frames=20_000)
    out = tmp_path / "same_seeds.md"
    same_seeds.main([str(tmp_path), "--out", str(out)])
    # it counted 4 seeds for the defaults alone (and 1 both); within 20k frames neither solves them
    assert "| novelty.stats_window=25600 | 2000 ep, 20k frames | 5 | 0 | 0 | 1 | 4 | 1 | – |" in out.read_text()


def test_a_cell_sharing_too_few_seeds_is_left_out(tmp_path):
    for seed in range(3):
        _run(tmp_path, "defaults", seed, 100)
        _run(tmp_path, "window", seed, 50, window=25600)
    out = tmp_path / "same_seeds.md"
    same_seeds.main([str(tmp_path), "--out", str(out), "--min-shared", "4"])
    assert "stats_window" not in out.read_text().split("cell without other overrides).")[1]
    same_seeds.main([str(tmp_path), "--out", str(out), "--min-shared", "3"])
    assert "| novelty.stats_window=25600 | 2000 ep | 3 | 3 | 0 | 0 | 0 | 1 | 0.50 |" in out.read_text()
