"""Run the authors' own notebook on this machine, with its episodes written like our runs.

The paper's Table 4 says the stored-reward variant solves MountainCar in 61% of runs; ours
goes silent (the reward is 0 from episode 3, ``stored_silence.md``) with the authors'
settings as far as we read them. This script runs their code itself
(github.com/markub3327/Dueling-DQN-with-AutoEncoder: ``dueling_dqn_with_ae.ipynb``, the
stored variant, or ``dueling_dqn_with_ae_v2.ipynb``, reward computed at update) so that the
two can be compared on the same machine, episode by episode.

The notebook's code cells run unchanged in one namespace, with three substitutions:

- ``wandb`` is a recorder: ``wandb.config`` holds the sweep's values (``epochs`` replaced
  by ``--episodes``), each committed ``wandb.log`` becomes a row of ``metrics.csv``;
- ``gymnasium.make`` makes ``--env`` whatever id the notebook names (it hard-codes one),
  and seeds the env's first reset with ``--seed``;
- ``print`` records the reward statistics the notebook prints after every episode
  (``reward_mean``, ``reward_std``, ``reward_count`` columns).

The IPython lines (``%env``), ``wandb.login`` / ``wandb.sweep`` / ``wandb.agent`` are not
run. TensorFlow is not a dependency of this package: install it beside it, e.g. in its own
venv, ``pip install tensorflow-cpu==2.21.0 tf-keras==2.21.0 gymnasium scikit-learn``. The
notebooks use the Keras 2 API, so this sets ``TF_USE_LEGACY_KERAS=1`` (tf-keras).

Example (from the repo root):
    python -m benchmarks.tools.authors_code /path/to/dueling_dqn_with_ae.ipynb \\
        --env MountainCar-v0 --episodes 30 --seed 0 --out benchmarks/results/authors_code/stored/seed0
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import linecache
import os
import re
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path

#: Notebook lines that only make sense in IPython or against the wandb service.
SKIPPED_LINE = re.compile(r"^\s*(%|wandb\.login\(|sweep_id\s*=\s*wandb\.sweep\(|wandb\.agent\()")
#: The numbers of the notebook's per-episode line "Int reward - Mean: [..], Stddev: [..], Count: ..".
STATS_LINE = re.compile(r"Int reward - Mean: (.*), Stddev: (.*), Count: (.*)")
NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def code_cells(notebook: Path) -> list[str]:
    """The notebook's code cells, without the lines listed in ``SKIPPED_LINE``."""
    cells = json.loads(notebook.read_text())["cells"]
    sources = ("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    return ["\n".join(line for line in source.splitlines() if not SKIPPED_LINE.match(line)) for source in sources]


class Recorder:
    """Stands in for ``wandb``: keeps the sweep's config and the last committed ``log`` (the last episode)."""

    def __init__(self, episodes: int, namespace: dict) -> None:
        self.episodes = episodes
        self._namespace = namespace
        self.config: types.SimpleNamespace | None = None
        self.last: dict = {}
        self._pending: dict = {}
        self.plot = types.SimpleNamespace(scatter=lambda *args, **kwargs: None)
        self.Table = lambda *args, **kwargs: None

    def init(self, config=None):
        sweep = self._namespace["sweep_config"]["parameters"]
        values = {name: spec["value"] for name, spec in sweep.items()}
        values["epochs"] = self.episodes
        self.config = types.SimpleNamespace(**values)
        self._start = time.perf_counter()
        return contextlib.nullcontext()

    def log(self, data: dict, commit: bool | None = None, step: int | None = None) -> None:
        self._pending.update({k: _scalar(v) for k, v in data.items()})
        if commit:
            self._pending["wall_time"] = time.perf_counter() - self._start
            self.last = self._pending
            self._pending = {}


def _first_number(text: str) -> float:
    """The first number of a printed tensor or variable (after ``numpy=`` when there is one)."""
    return float(NUMBER.findall(text.split("numpy=")[-1])[0])


def _scalar(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return value


def make_gymnasium(real, env_id: str, seed: int) -> types.SimpleNamespace:
    """A ``gymnasium`` whose ``make`` ignores the notebook's id and seeds the first reset."""

    def make(_notebook_id: str, **kwargs):
        env = real.make(env_id, **kwargs)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        return env

    return types.SimpleNamespace(make=make)


def run_notebook(notebook: Path, env_id: str, episodes: int, seed: int,
                 on_episode: Callable[[dict], None], log: Callable[..., None] = print) -> None:
    """Runs the notebook's ``run()`` for ``episodes`` episodes, calling ``on_episode`` after each."""
    os.environ.setdefault("TF_USE_LEGACY_KERAS", "1")
    import gymnasium

    namespace: dict = {"__name__": "authors_notebook"}
    recorder = Recorder(episodes, namespace)

    def record_print(*args, **kwargs) -> None:
        text = " ".join(map(str, args))
        match = STATS_LINE.search(text)
        if match:
            mean, std, count = (_first_number(group) for group in match.groups())
            on_episode({**recorder.last, "reward_mean": mean, "reward_std": std, "reward_count": count})
        else:
            log(text, **kwargs)

    namespace["print"] = record_print
    tf_seeded = False
    real_wandb = sys.modules.get("wandb")
    sys.modules["wandb"] = recorder
    try:
        for number, cell in enumerate(code_cells(notebook)):
            # in linecache, so that AutoGraph can read the source of the notebook's methods as in Jupyter
            filename = f"{notebook}#cell{number}"
            linecache.cache[filename] = (len(cell), None, cell.splitlines(True), filename)
            exec(compile(cell, filename, "exec"), namespace)
            if "tf" in namespace and not tf_seeded:
                # Python's, NumPy's and TensorFlow's generators: Keras draws unseeded initialisers from Python's
                namespace["tf"].keras.utils.set_random_seed(seed)
                tf_seeded = True
        namespace["gymnasium"] = make_gymnasium(gymnasium, env_id, seed)
        namespace["run"]()
    finally:
        if real_wandb is None:
            del sys.modules["wandb"]
        else:
            sys.modules["wandb"] = real_wandb


class EpisodeLog:
    """``metrics.csv`` written one episode at a time (nothing lost on interruption), then ``summary.json``."""

    FIELDS = ("episode", "frames", "length", "score", "intrinsic_score", "temperature",
              "reward_mean", "reward_std", "reward_count", "wall_time")

    def __init__(self, out: Path, threshold: float) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.out, self.threshold = out, threshold
        self.episodes, self.frames, self.last_score = 0, 0, None
        self._file = (out / "metrics.csv").open("w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.FIELDS)
        self._writer.writeheader()

    def append(self, row: dict) -> dict:
        """Writes one episode (a committed ``wandb.log`` with the reward statistics); returns the csv row."""
        self.episodes += 1
        self.frames += int(row["steps"])
        self.last_score = row["score"]
        line = {"episode": self.episodes, "frames": self.frames, "length": int(row["steps"]),
                "score": row["score"], "intrinsic_score": row["int_score"], "temperature": row["temperature"],
                "reward_mean": row["reward_mean"], "reward_std": row["reward_std"],
                "reward_count": row["reward_count"], "wall_time": round(row["wall_time"], 3)}
        self._writer.writerow(line)
        self._file.flush()
        return line

    def close(self, meta: dict, stop_reason: str) -> dict:
        """Writes ``summary.json``; returns it."""
        self._file.close()
        solved = self.last_score is not None and self.last_score > self.threshold
        summary = {"solved": solved, "stop_reason": "solved" if solved else stop_reason,
                   "episodes": self.episodes, "frames": self.frames,
                   "winning_score": self.last_score if solved else None, "threshold": self.threshold, **meta}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        return summary


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("notebook", type=Path, help="dueling_dqn_with_ae.ipynb or dueling_dqn_with_ae_v2.ipynb")
    parser.add_argument("--env", default="MountainCar-v0", help="gymnasium id (the notebook's is replaced)")
    parser.add_argument("--episodes", type=int, default=2000, help="the notebook's epochs (2000 in the paper)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="dir for metrics.csv and summary.json")
    args = parser.parse_args(argv)
    if not args.notebook.is_file():
        parser.error(f"notebook not found: {args.notebook}")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1; got {args.episodes}")
    try:
        import gymnasium
        threshold = gymnasium.spec(args.env).reward_threshold
    except Exception as error:  # gymnasium raises several kinds for an unknown id
        parser.error(f"--env {args.env!r}: {error}")
    episodes = EpisodeLog(args.out, threshold)

    def progress(row: dict) -> None:
        line = episodes.append(row)
        print(f"episode {line['episode']}/{args.episodes}: score {line['score']:.0f}, intrinsic "
              f"{line['intrinsic_score']:.3f}, reward mean {line['reward_mean']:.4g} std {line['reward_std']:.4g}, "
              f"{line['frames']} frames, {line['wall_time']:.0f} s", flush=True)

    start, stop_reason = time.perf_counter(), "interrupted"
    try:
        run_notebook(args.notebook, args.env, args.episodes, args.seed, progress)
        stop_reason = "max_episodes"
    finally:
        meta = {"env": args.env, "notebook": args.notebook.name, "seed": args.seed,
                "wall_time": time.perf_counter() - start, "command": " ".join(sys.argv)}
        summary = episodes.close(meta, stop_reason)
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
