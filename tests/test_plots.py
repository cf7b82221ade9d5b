import numpy as np
import pytest

from conftest import TINY, make_config
from torchrl_novelty.analysis.plots import latent_embedding, main, plot_latent, plot_scores
from torchrl_novelty.app.train import train


@pytest.fixture(scope="module")
def solved_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    # Acrobot's 6-D observation gives a 3-D latent code; an early random episode soon ends
    # before the 500-step limit.
    train(make_config("env=gym", "env.id=Acrobot-v1", "env.threshold=-499", "seed=1", *TINY), run_dir)
    return run_dir


def test_winner_holds_the_winning_episode_and_earlier_states(solved_run):
    import torch

    winner = torch.load(solved_run / "winner.pt", weights_only=True)
    rows = (solved_run / "metrics.csv").read_text().splitlines()[1:]
    length, frames = int(rows[-1].split(",")[2]), int(rows[-1].split(",")[1])
    assert winner["states"]["winning"].shape == (length, 6)
    assert winner["states"]["other"].shape == (min(2000, frames - length), 6)


def test_scores_and_latent_pngs_are_written(solved_run, tmp_path):
    assert plot_scores(solved_run, tmp_path / "s.png").stat().st_size > 1000
    assert plot_latent(solved_run, tmp_path / "l.png").stat().st_size > 1000  # 3-D latent: joint t-SNE


def test_latent_embedding_by_dimension():
    rng = np.random.default_rng(0)
    assert latent_embedding(rng.normal(size=(5, 1)))[:, 1].tolist() == [1.0] * 5
    codes = rng.normal(size=(5, 2))
    assert (latent_embedding(codes) == codes).all()
    assert latent_embedding(rng.normal(size=(40, 3))).shape == (40, 2)


def test_plots_command_explains_a_missing_run(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 1
    assert "error:" in capsys.readouterr().err


def test_plots_command_names_files_with_a_prefix(solved_run, tmp_path, capsys):
    assert main([str(solved_run), "--out", str(tmp_path), "--prefix", "acrobot"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["acrobot_latent.png", "acrobot_scores.png"]
    assert f"wrote {tmp_path / 'acrobot_scores.png'}" in capsys.readouterr().out


def test_plots_command_makes_no_directory_for_a_missing_run(tmp_path):
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "figs")]) == 1
    assert not (tmp_path / "figs").exists() and not (tmp_path / "nope").exists()


@pytest.mark.parametrize("choice", ["reward=extrinsic", "novelty=rnd"])
def test_a_winner_without_a_latent_code_gets_its_scores_plot_and_a_note(choice, tmp_path, capsys):
    run_dir = tmp_path / "run"
    train(make_config("env=gym", "env.id=CartPole-v1", "env.threshold=20", choice, *TINY), run_dir)
    assert (run_dir / "winner.pt").is_file()
    assert main([str(run_dir), "--out", str(tmp_path / "figs")]) == 0  # it was an error, exit status 1
    out, err = capsys.readouterr()
    assert [p.name for p in (tmp_path / "figs").iterdir()] == ["scores.png"] and "wrote" in out
    assert err.startswith("no latent plot: ")
