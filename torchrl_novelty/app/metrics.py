"""Per-episode metrics: ``metrics.csv`` and ``timing.csv`` in the run dir, plus a TorchRL logger;
:func:`cpu_model` names the machine the wall-clock numbers come from.

``intrinsic_score`` is the episode's sum of intrinsic rewards: as stored with
``timing=stored``; with ``timing=update`` its next states scored in one batch, with
frozen statistics, by the detector as it is when the episode ends.
``metrics.csv`` holds only what the seed determines (same seed and threads give
the same file); wall-clock numbers go to ``timing.csv``. Both are flushed every
episode, so a killed run keeps every finished episode.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import torch
from torchrl.record.loggers import Logger, get_logger

__all__ = ["METRICS", "TIMING", "CsvTable", "MetricsWriter", "cpu_model", "read_metrics"]

METRICS = (
    "episode",
    "frames",
    "length",
    "score",
    "intrinsic_score",
    "temperature",
    "loss_dqn",
    "loss_novelty",
    "reward_mean",
    "reward_std",
    "updates",
)
TIMING = ("episode", "wall_time", "fps")


def _format(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


class CsvTable:
    """A CSV file of ``columns``, flushed every row; a resumed run keeps the rows whose ``key`` is at most
    ``keep_until`` (those logged before its checkpoint), a fresh run (``keep_until=None``) none."""

    def __init__(self, path: Path, columns: tuple[str, ...], keep_until: int | None, key: str = "episode") -> None:
        self.columns = columns
        rows = read_metrics(path) if keep_until is not None and path.is_file() else []
        self._file = open(path, "w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)
        for row in rows:
            if int(row[key]) <= keep_until:
                self._writer.writerow([row[c] for c in columns])
        self._file.flush()

    def write(self, row: dict[str, Any]) -> None:
        self._writer.writerow([_format(row.get(c)) for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class MetricsWriter:
    """Writes one row per episode to the run dir and to a TorchRL logger.

    Args:
        run_dir: the run's output directory.
        backend: ``csv``, ``tensorboard``, ``wandb`` (offline), ``mlflow`` or ``none``.
        experiment: the experiment name the logger files its data under.
        resume_episode: when resuming, rows after this episode are dropped
            (they were logged after the checkpoint the run restarts from).
        resume_frames: when resuming, the checkpoint's frame count: the ``csv`` logger's rows
            past it (its steps are frames) are dropped likewise. Other backends keep what they logged.

    Example:
        >>> import tempfile
        >>> run_dir = Path(tempfile.mkdtemp())
        >>> writer = MetricsWriter(run_dir, "none", "demo")
        >>> writer.write({"episode": 1, "frames": 200, "score": -200.0, "wall_time": 1.5, "fps": 133.3})
        >>> writer.close()
        >>> read_metrics(run_dir / "metrics.csv")[0]["score"]
        '-200.0'
    """

    def __init__(
        self,
        run_dir: Path,
        backend: str,
        experiment: str,
        resume_episode: int | None = None,
        resume_frames: int | None = None,
    ) -> None:
        self.metrics = CsvTable(run_dir / "metrics.csv", METRICS, resume_episode)
        self.timing = CsvTable(run_dir / "timing.csv", TIMING, resume_episode)
        self.logger: Logger | None = None
        if backend == "csv":  # a fresh run drops every row an earlier run in this dir left
            _drop_csv_scalars_after(run_dir / "logs", resume_frames or 0)
        if backend != "none":
            kwargs: dict[str, Any] = {}
            if backend == "wandb":
                kwargs = {"offline": True, "save_dir": str(run_dir / "logs")}
            elif backend == "mlflow":
                kwargs = {"tracking_uri": (run_dir / "logs" / "mlruns").as_uri()}
            self.logger = get_logger(backend, str(run_dir / "logs"), experiment, **kwargs)

    def write(self, row: dict[str, Any]) -> None:
        """Records one episode (keys of :data:`METRICS` and :data:`TIMING`)."""
        self.metrics.write(row)
        self.timing.write(row)
        self.log_scalars({key: value for key, value in row.items() if key not in ("episode", "frames")},
                         int(row["frames"]))

    def log_scalars(self, values: dict[str, Any], frames: int) -> None:
        """Sends ``values`` to the logger at step ``frames``, leaving out those that are ``None`` or NaN."""
        if self.logger is None:
            return
        for key, value in values.items():
            if value is not None and not (isinstance(value, float) and math.isnan(value)):
                self.logger.log_scalar(key, float(value), step=frames)

    def close(self) -> None:
        self.metrics.close()
        self.timing.close()


def _drop_csv_scalars_after(logs: Path, step: int) -> None:
    """Removes the rows past ``step`` from TorchRL's ``CSVLogger`` files (``<name>/scalars/<key>.csv``,
    one ``step,value`` line each), which it appends to."""
    for path in logs.glob("*/scalars/*.csv"):
        lines = path.read_text().splitlines(keepends=True)
        path.write_text("".join(line for line in lines if int(line.split(",", 1)[0]) <= step))


def read_metrics(path: str | Path) -> list[dict[str, str]]:
    """Reads ``metrics.csv`` (or ``timing.csv``) as a list of rows."""
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


def cpu_model() -> str:
    """The machine's CPU, core count and the vector instructions torch uses, to say where wall-clock
    numbers were measured (one CPU name can hide machines of very different speed).

    Example:
        >>> cpu_model().endswith(")")  # e.g. 'Intel(R) Xeon(R) Processor @ 2.00GHz (2 cores, AVX512)'
        True
    """
    cores = f"{os.cpu_count()} cores, {torch.backends.cpu.get_cpu_capability()}"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + f" ({cores})"
    except OSError:
        pass
    return cores
