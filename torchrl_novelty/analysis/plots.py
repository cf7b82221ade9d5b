"""Figures of a run: ``python -m torchrl_novelty.analysis.plots RUN_DIR [--out DIR] [--prefix NAME]``.

- ``scores.png``: the extrinsic and intrinsic score per episode, each min-max
  normalised to [0, 1] (the paper's Figures 2/4/6/8);
- ``latent.png``: the detector's latent codes of the winning episode's states and
  of states seen before it (Figures 3/5/7/9). With more than two latent dims both
  sets go through **one** t-SNE fit, so their positions are comparable (the
  authors fitted the sets separately); two dims are drawn as they are, one dim
  as two strips (earlier states at y=0, the winning episode at y=1);
- :func:`plot_learning_curves`, over many runs (the report's ``--curves``): the
  share of runs solved against frames, and the median extrinsic score per episode.

``--prefix NAME`` names the files ``NAME_scores.png`` and ``NAME_latent.png``, so one
directory can hold the figures of one run per env.

Needs the ``[analysis]`` extra (matplotlib, scikit-learn).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from torchrl_novelty.app.checkpoint import load_checkpoint
from torchrl_novelty.app.metrics import read_metrics

__all__ = ["NoLatentCode", "plot_scores", "plot_latent", "plot_learning_curves", "latent_embedding", "main"]


class NoLatentCode(ValueError):
    """A winner with no latent code to plot: the extrinsic baseline (no detector), RND or counts."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _normalise(values: np.ndarray) -> np.ndarray:
    span = values.max() - values.min()
    return np.zeros_like(values) if span == 0 else (values - values.min()) / span


def plot_scores(run_dir: str | Path, out: str | Path) -> Path:
    """Draws the normalised extrinsic and intrinsic score per episode of ``run_dir``."""
    rows = read_metrics(Path(run_dir) / "metrics.csv")
    if not rows:
        raise ValueError(f"{run_dir}/metrics.csv has no episodes yet")
    episodes = np.array([int(r["episode"]) for r in rows])
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(episodes, _normalise(np.array([float(r["score"]) for r in rows])), label="extrinsic score")
    if rows[0]["intrinsic_score"] != "":
        ax.plot(episodes, _normalise(np.array([float(r["intrinsic_score"]) for r in rows])),
                label="intrinsic score", alpha=0.8)
    cfg = OmegaConf.load(Path(run_dir) / "config.yaml")
    ax.set(xlabel="episode", ylabel="normalised score", title=f"{cfg.env.id}, reward={cfg.reward.mode}, "
           f"timing={cfg.timing.name}, seed={cfg.seed}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def latent_embedding(codes: np.ndarray, seed: int = 0) -> np.ndarray:
    """2-D positions of latent codes: t-SNE (one joint fit) above 2 dims, as-is at 2, a strip at 1.

    Examples:
        >>> latent_embedding(np.array([[0.5], [2.0]])).tolist()
        [[0.5, 1.0], [2.0, 1.0]]
    """
    if codes.shape[1] == 1:
        return np.column_stack([codes[:, 0], np.ones(len(codes))])
    if codes.shape[1] == 2:
        return codes
    from sklearn.manifold import TSNE

    perplexity = min(30.0, max(2.0, (len(codes) - 1) / 3))
    return TSNE(n_components=2, perplexity=perplexity, random_state=seed, init="pca").fit_transform(codes)


def plot_latent(run_dir: str | Path, out: str | Path) -> Path:
    """Draws the latent codes of the winning episode's states against earlier states.

    Raises:
        NoLatentCode: the run has no detector (``reward=extrinsic``) or one without a latent code.
    """
    from torchrl_novelty.app.builders import make_detector

    winner = load_checkpoint(Path(run_dir) / "winner.pt")
    if winner.get("novelty") is None or "states" not in winner:
        raise NoLatentCode(f"{run_dir}/winner.pt holds no detector or no states to plot")
    cfg = OmegaConf.create(winner["config"])
    states = winner["states"]
    detector = make_detector(cfg, states["winning"].shape[-1])
    prefix = "detector."
    detector.load_state_dict({k[len(prefix):]: v for k, v in winner["novelty"].items() if k.startswith(prefix)})
    if not hasattr(getattr(detector, "detector", detector), "encode"):
        raise NoLatentCode(f"the {cfg.novelty.name} detector of {run_dir} has no latent code to plot")
    with torch.no_grad():
        codes = detector.encode(torch.cat([states["other"], states["winning"]])).numpy()
    points = latent_embedding(codes, seed=cfg.seed)
    n_other = len(states["other"])
    if codes.shape[1] == 1:  # two strips, so the sets do not hide each other
        points[:n_other, 1] = 0.0
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(*points[:n_other].T, s=4, alpha=0.4, label="states before the winning episode")
    ax.scatter(*points[n_other:].T, s=6, alpha=0.8, label="winning episode")
    method = {1: "latent code (1-D strip)", 2: "latent code"}.get(codes.shape[1], "joint t-SNE of latent codes")
    ax.set(title=f"{cfg.env.id}: {method}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def plot_learning_curves(groups: dict[str, list[Path]], title: str, out: str | Path) -> Path:
    """Draws, for each labelled group of finished run dirs, two learning curves.

    Left: the share of the group's runs solved by a given frame (a run stops when it
    solves, so this is the curve a success rate is read from). Right: the median and
    interquartile band of the extrinsic score per episode, over the runs that reached
    that episode, drawn while at least two runs (or the only one) remain.

    Args:
        groups: label -> run dirs, each holding ``metrics.csv`` and ``summary.json``.
        title: the figure's title (the env).
        out: the PNG to write.

    Returns:
        The path written.
    """
    plt = _pyplot()
    fig, (solved_ax, score_ax) = plt.subplots(1, 2, figsize=(11, 4))
    for label, run_dirs in sorted(groups.items()):
        summaries = [json.loads((Path(d) / "summary.json").read_text()) for d in run_dirs]
        end = max(s["frames"] for s in summaries)
        # the first win's frames (a stop=greedy_solved run trains on past it; older summaries stop there)
        solved_at = np.sort([s.get("first_win_frames") or s["frames"] for s in summaries if s["solved"]])
        frames = np.concatenate([[0], solved_at, [end]])
        share = np.concatenate([[0], np.arange(1, len(solved_at) + 1), [len(solved_at)]]) / len(summaries)
        (line,) = solved_ax.step(frames, share, where="post", label=f"{label} (n={len(summaries)})")
        scores = [np.array([float(r["score"]) for r in read_metrics(Path(d) / "metrics.csv")]) for d in run_dirs]
        longest = max(len(s) for s in scores)
        keep = min(2, len(scores))
        episodes, q1, q2, q3 = [], [], [], []
        for episode in range(longest):
            values = [s[episode] for s in scores if len(s) > episode]
            if len(values) < keep:
                break
            episodes.append(episode + 1)
            for quartiles, value in zip((q1, q2, q3), np.percentile(values, [25, 50, 75])):
                quartiles.append(value)
        score_ax.plot(episodes, q2, color=line.get_color(), label=label)
        score_ax.fill_between(episodes, q1, q3, color=line.get_color(), alpha=0.2)
    solved_ax.set(xlabel="frames", ylabel="share of runs solved", ylim=(0, 1.02), title=f"{title}: runs solved")
    score_ax.set(xlabel="episode", ylabel="extrinsic score (median, IQR)", title=f"{title}: score per episode")
    solved_ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_novelty.analysis.plots", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="directory for the PNGs (default: the run dir)")
    parser.add_argument("--prefix", default="", help="file name prefix: NAME gives NAME_scores.png, NAME_latent.png")
    args = parser.parse_args(argv)
    out = args.out or args.run_dir
    stem = f"{args.prefix}_" if args.prefix else ""
    if not args.run_dir.is_dir():
        sys.stderr.write(f"error: no run directory {args.run_dir}\n")
        return 1
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [plot_scores(args.run_dir, out / f"{stem}scores.png")]
        if (args.run_dir / "winner.pt").is_file():
            written.append(plot_latent(args.run_dir, out / f"{stem}latent.png"))
    except NoLatentCode as err:
        sys.stderr.write(f"no latent plot: {err}\n")
    except (FileNotFoundError, ValueError) as err:
        sys.stderr.write(f"error: {err}\n")
        return 1
    sys.stdout.write("".join(f"wrote {path}\n" for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
