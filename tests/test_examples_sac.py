"""examples/sac_novelty.py: SAC with the novelty bonus scored at sampling time (tiny budgets)."""

import json

import pytest
import torch

from conftest import ROOT, load_script

sac = load_script(ROOT / "examples" / "sac_novelty.py")

#: A run of seconds: 200 frames, 100 of them random, 20 updates of tiny networks, 3 greedy episodes of 50 steps.
TINY = dict(frames=200, init_random_frames=100, frames_per_batch=100, hidden=(16,), batch_size=16,
            utd_ratio=0.2, eval_every=100, eval_episodes=3, eval_max_steps=50)


def _filled(parts, frames=200):
    parts.buffer.extend(parts.env.rollout(frames, parts.actor, break_when_any_done=False))
    return parts


def test_the_sac_loss_learns_from_eq_4s_mixed_reward():
    parts = sac.build(beta=0.5, frames=200, hidden=(16,), batch_size=64, eval_episodes=1)
    assert parts.loss.tensor_keys.reward == "mixed_reward"
    assert parts.loss.value_estimator.tensor_keys.reward == "mixed_reward"
    batch = sac.mix_rewards(_filled(parts).buffer.sample(), parts.beta)
    intrinsic = batch["next", "intrinsic_reward"]
    assert (intrinsic > 0).any()  # the buffer's NoveltyReward scored the sampled batch
    torch.testing.assert_close(batch["next", "mixed_reward"], batch["next", "reward"] + 0.5 * intrinsic)


def test_the_bonus_changes_the_critics_loss():
    parts = sac.build(beta=0.5, frames=200, hidden=(16,), batch_size=64, eval_episodes=1)
    batch = _filled(parts).buffer.sample()
    torch.manual_seed(0)  # the actor samples the next action: the same draw for both
    with_bonus = parts.loss(sac.mix_rewards(batch.clone(), 0.5))["loss_qvalue"]
    torch.manual_seed(0)
    without = parts.loss(sac.mix_rewards(batch.clone(), 0.0))["loss_qvalue"]
    assert not torch.isclose(with_bonus, without)


def test_without_the_bonus_the_loss_reads_the_env_reward_and_no_detector_runs():
    parts = sac.build(bonus=False, frames=200, hidden=(16,), batch_size=16, eval_episodes=1)
    assert parts.loss.tensor_keys.reward == "reward"
    assert parts.novelty is None
    assert "intrinsic_reward" not in _filled(parts).buffer.sample()["next"].keys()


def test_a_seed_reproduces_the_run():
    first, second = sac.train(seed=3, **TINY), sac.train(seed=3, **TINY)
    assert first["evaluations"] == second["evaluations"]
    assert [e["frames"] for e in first["evaluations"]] == [100, 200]


def test_the_command_line_writes_the_result_file(tmp_path):
    out = tmp_path / "run.json"
    sac.main(["--frames", "200", "--frames-per-batch", "100", "--init-random-frames", "100", "--hidden", "16",
              "--batch-size", "16", "--eval-every", "200", "--eval-episodes", "2", "--eval-max-steps", "20", "--no-bonus",
              "--threshold", "90", "--output", str(out)])
    result = json.loads(out.read_text())
    assert result["settings"]["bonus"] is False
    assert result["final"]["frames"] == 200
    assert result["frames_to_threshold"] is None  # 20 greedy steps never reach the flag


@pytest.mark.parametrize("flag, value, message", [
    ("--beta", "-1", "--beta must be >= 0"),
    ("--frames", "0", "--frames must be > 0"),
    ("--env", "NoSuchEnv-v0", "--env 'NoSuchEnv-v0' could not be made"),
    ("--novelty-key", "pixels", "--novelty-key 'pixels' is not an observation of MountainCarContinuous-v0"),
    ("--policy-keys", "goal", "--policy-keys ['goal'] are not observations of MountainCarContinuous-v0"),
])
def test_bad_input_names_the_flag(flag, value, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        sac.main([flag, value])


def test_a_dict_observation_maze_feeds_the_detector_the_agents_own_state():
    pytest.importorskip("gymnasium_robotics")
    parts = sac.build("PointMaze_UMaze-v3", policy_keys=["observation", "desired_goal"],
                      novelty_key="observation", frames=200, hidden=(16,), batch_size=16, eval_episodes=1)
    assert parts.novelty.detector.n_features == 4  # x, y and their velocities; not the goal
    assert parts.actor.module[0].in_keys == [sac.POLICY_INPUT]
    batch = sac.mix_rewards(_filled(parts, 50).buffer.sample(), parts.beta)
    assert batch[sac.POLICY_INPUT].shape[-1] == 6


def test_the_summary_counts_runs_at_the_threshold_with_a_wilson_interval(tmp_path):
    summary = load_script(ROOT / "examples" / "sac_summary.py")

    def run(seed, returns):
        evaluations = [{"frames": 5000 * (i + 1), "mean_return": r} for i, r in enumerate(returns)]
        return {"settings": {"seed": seed}, "evaluations": evaluations, "final": evaluations[-1]}

    for seed, returns in enumerate([[0, 91, 93], [0, 0, 95], [0, 0, -5]]):
        (tmp_path / f"mcc_bonus_seed{seed}.json").write_text(json.dumps(run(seed, returns)))
    (tmp_path / "mcc_nobonus_seed0.json").write_text(json.dumps(run(0, [0, 0, 0])))
    result = summary.main([str(tmp_path), "--threshold", "90"])
    assert result["bonus"]["solved"] == 2
    assert result["bonus"]["frames_to_threshold"] == [10000, 15000, None]
    assert result["bonus"]["wilson_95"] == [0.208, 0.939]
    assert result["nobonus"]["solved"] == 0
    assert (tmp_path / "mcc_summary.json").exists()
