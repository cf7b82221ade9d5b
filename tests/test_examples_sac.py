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


def test_the_kept_best_is_the_first_highest_periodic_evaluation():
    result = sac.train(seed=3, **TINY)
    returns = [e["mean_return"] for e in result["evaluations"]]
    best = result["best"]
    assert best["selection_mean_return"] == max(returns)
    assert best["frames"] == result["evaluations"][returns.index(max(returns))]["frames"]


def test_the_kept_policy_has_the_weights_of_its_evaluation_not_the_latest():
    actor, best = torch.nn.Linear(2, 1), sac.BestPolicy()
    best.offer(actor, {"frames": 100, "mean_return": 5.0})
    kept_weight = actor.weight.detach().clone()
    with torch.no_grad():
        actor.weight.add_(1.0)
    assert not best.offer(actor, {"frames": 200, "mean_return": 4.0})
    torch.testing.assert_close(best.policy(actor).weight, kept_weight)
    torch.testing.assert_close(actor.weight, kept_weight + 1.0)  # the trained actor is left as it is


def test_the_kept_best_is_re_evaluated_on_episodes_seeded_apart_from_the_selection(monkeypatch):
    eval_seeds = []

    def recording_make_env(env_id, seed, policy_keys=("observation",), num_envs=0):
        if num_envs:
            eval_seeds.append(seed)
        return make_env(env_id, seed, policy_keys, num_envs)

    make_env = sac.make_env
    monkeypatch.setattr(sac, "make_env", recording_make_env)
    result = sac.train(seed=3, **TINY)
    assert eval_seeds == [3 + sac.SELECTION_SEED_OFFSET, 3 + sac.REEVALUATION_SEED_OFFSET]
    assert result["best"]["eval_seed"] == 3 + sac.REEVALUATION_SEED_OFFSET
    assert set(result["best"]) >= {"frames", "selection_mean_return", "mean_return", "success_rate"}


def test_the_command_line_writes_the_result_file_and_the_kept_weights(tmp_path):
    out, weights = tmp_path / "run.json", tmp_path / "best.pt"
    sac.main(["--frames", "200", "--frames-per-batch", "100", "--init-random-frames", "100", "--hidden", "16",
              "--batch-size", "16", "--eval-every", "200", "--eval-episodes", "2", "--eval-max-steps", "20", "--no-bonus",
              "--threshold", "90", "--output", str(out), "--best-output", str(weights)])
    result = json.loads(out.read_text())
    assert result["settings"]["bonus"] is False
    assert result["final"]["frames"] == 200
    assert result["frames_to_threshold"] is None  # 20 greedy steps never reach the flag
    assert result["best"]["frames"] == 200
    actor, _ = sac.make_sac(sac.make_env("MountainCarContinuous-v0", 0), "observation", (16,))
    actor.load_state_dict(torch.load(weights))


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


def test_the_summary_counts_kept_best_policies_whose_re_evaluation_reaches_the_threshold(tmp_path):
    summary = load_script(ROOT / "examples" / "sac_summary.py")

    def run(seed, final, kept):
        evaluations = [{"frames": 5000, "mean_return": final}]
        return {"settings": {"seed": seed}, "evaluations": evaluations, "final": evaluations[-1],
                "best": {"frames": 5000, "selection_mean_return": final, "mean_return": kept}}

    for seed, (final, kept) in enumerate([(89.0, 92.0), (95.0, 89.5), (91.0, 90.0)]):
        (tmp_path / f"mcc40k_bonus_seed{seed}.json").write_text(json.dumps(run(seed, final, kept)))
        (tmp_path / f"mcc40k_nobonus_seed{seed}.json").write_text(json.dumps(run(seed, 0.0, 0.0)))
    result = summary.main([str(tmp_path), "--prefix", "mcc40k", "--threshold", "90", "--seeds", "0", "1"])
    assert result["bonus"]["seeds"] == [0, 1]
    assert result["bonus"]["solved"] == 1
    assert result["bonus"]["kept_best"]["solved"] == 1  # seed 0's kept policy, not seed 1's
    assert result["bonus"]["kept_best"]["re_evaluated"] == [92.0, 89.5]
    assert result["nobonus"]["kept_best"]["solved"] == 0


def test_the_summary_pools_the_final_episodes_of_a_success_rate(tmp_path):
    summary = load_script(ROOT / "examples" / "sac_summary.py")
    for arm, rates in (("bonus", [0.85, 0.35]), ("nobonus", [0.0, 0.1])):
        for seed, rate in enumerate(rates):
            evaluations = [{"frames": 20000, "mean_return": 0.0, "success_rate": rate}]
            run = {"settings": {"seed": seed, "eval_episodes": 100}, "evaluations": evaluations,
                   "final": evaluations[-1]}
            (tmp_path / f"maze_{arm}_seed{seed}.json").write_text(json.dumps(run))
    result = summary.main([str(tmp_path), "--prefix", "maze", "--metric", "success_rate", "--threshold", "0.5"])
    assert result["bonus"]["final_episodes"]["successes"] == 120
    assert result["bonus"]["final_episodes"]["episodes"] == 200
    assert result["nobonus"]["final_episodes"]["successes"] == 10
