from torchrl_novelty.app.metrics import MetricsWriter, read_metrics


def _episode(episode):
    return {"episode": episode, "frames": 100 * episode, "score": -float(episode), "wall_time": 1.0, "fps": 100.0}


def _write(run_dir, episodes, **resume):
    writer = MetricsWriter(run_dir, "csv", "demo", **resume)
    for episode in episodes:
        writer.write(_episode(episode))
    writer.close()


def test_a_resume_drops_what_was_logged_after_the_checkpoint_in_every_file(tmp_path):
    _write(tmp_path, [1, 2, 3, 4])  # killed after episode 4; the checkpoint was at episode 2
    _write(tmp_path, [3, 4, 5], resume_episode=2, resume_frames=200)
    assert [row["episode"] for row in read_metrics(tmp_path / "metrics.csv")] == ["1", "2", "3", "4", "5"]
    assert [row["episode"] for row in read_metrics(tmp_path / "timing.csv")] == ["1", "2", "3", "4", "5"]
    (score,) = tmp_path.glob("logs/*/scalars/score.csv")
    assert [line.split(",")[0] for line in score.read_text().splitlines()] == ["100", "200", "300", "400", "500"]
