"""Run dirs as records, and their grouping into the report's cells.

A run dir is any directory holding the ``config.yaml`` a run writes when it starts.
:func:`collect_runs` reads every one under some roots; :func:`group_runs` pools them by
env, reward, timing and any other command-line override whose value differs between
runs (seeds pool; the ``budget`` does not split a group). The report and the benchmark
scripts that read many runs (``failure_modes.py``, ``value_bounds.py``, ...) start here.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from torchrl_novelty.app.config import ABSENT
from torchrl_novelty.app.stops import OUTCOME_STOPS
from torchrl_novelty.app.defaults import GROUP_KEYS, compose_defaults, default_choices, group_overrides
from torchrl_novelty.app.rundir import RUN_DIR_FORMAT, read_summary, saved_overrides

__all__ = ["GroupKey", "RunRecord", "collect_runs", "default_choices", "group_name", "group_runs"]

log = logging.getLogger(__name__)

@dataclass
class RunRecord:
    """One run dir as the report reads it: its config, its command-line overrides and its summary.

    Example:
        >>> from omegaconf import OmegaConf
        >>> record = RunRecord(Path("runs/acrobot/seed3"), OmegaConf.create(
        ...     {"seed": 3, "env": {"id": "Acrobot-v1"}, "reward": {"mode": "intrinsic"}, "timing": {"name": "update"}}))
        >>> record.env, record.seed, record.name, record.finished
        ('Acrobot-v1', 3, 'acrobot/seed3', False)
    """

    path: Path
    #: the run's ``config.yaml``
    config: DictConfig = field(repr=False)
    #: the command-line overrides (``.hydra/overrides.yaml``) as ``{key: value}``, without ``+``/``~``
    choices: dict[str, str] = field(default_factory=dict)
    #: the run's ``summary.json``, or ``None`` while it runs (or after it died)
    summary: dict[str, Any] | None = None

    @property
    def env(self) -> str:
        """The gymnasium id, e.g. ``"CartPole-v1"``."""
        return self.config.env.id

    @property
    def reward(self) -> str:
        """The reward mode: ``extrinsic``, ``intrinsic``, ``sum`` or ``dual``."""
        return self.config.reward.mode

    @property
    def timing(self) -> str:
        """When the intrinsic reward is computed: ``stored`` or ``update``."""
        return self.config.timing.name

    @property
    def seed(self) -> int:
        """The run's seed."""
        return self.config.seed

    @property
    def overridden(self) -> set[str]:
        """The keys the run overrode on the command line, minus non-grouping ones."""
        return {key for key in self.choices
                if key not in _NOT_GROUPING and not key.startswith(_NOT_GROUPING_PREFIXES)}

    @property
    def group_choices(self) -> dict[str, str]:
        """The run's overrides, with its choice in each group of the defaults list taken from its resolved config.

        Its overrides may lack those choices (a run resumed by hand has ``resume=...`` only), and
        the defaults its other keys are compared with depend on them; a config without a group's
        key (an older run's) keeps the override's choice.
        """
        resolved = {group: OmegaConf.select(self.config, key) for group, key in GROUP_KEYS.items()}
        return {**self.choices, **{group: str(value) for group, value in resolved.items() if value is not None}}

    @property
    def name(self) -> str:
        """The run dir and its parent, e.g. ``cartpole-intrinsic-update/seed3``."""
        return f"{self.path.parent.name}/{self.path.name}"

    @property
    def budget(self) -> tuple[int, float]:
        """``(max_episodes, max_frames)``, ``max_frames`` ``inf`` when uncapped."""
        return self.config.budget.max_episodes, self.config.budget.max_frames or math.inf

    @property
    def finished(self) -> bool:
        """Whether the run's outcome is known: solved, out of budget or diverged (a NaN: not solved);
        not interrupted or still running."""
        return self.summary is not None and self.summary["stop_reason"] in OUTCOME_STOPS


def collect_runs(roots: list[Path]) -> list[RunRecord]:
    """Every run dir under ``roots`` (found by its ``config.yaml``)."""
    records = []
    for root in roots:
        for config_path in sorted(Path(root).rglob("config.yaml")):
            if config_path.parent.name == ".hydra":
                continue
            summary = read_summary(config_path.parent)
            if summary is not None and summary.get("format") != RUN_DIR_FORMAT:
                raise ValueError(f"{config_path.parent} is a run dir of format {summary.get('format', 1)}, this version "
                                 f"reads format {RUN_DIR_FORMAT}: python -m torchrl_novelty.app.migrate {root}")
            records.append(RunRecord(path=config_path.parent, config=OmegaConf.load(config_path),
                                     choices=_choices(config_path.parent), summary=summary))
    return records


#: Overrides that never split a group: the grouping columns themselves, what does not change results,
#: and the budget, which is reported in its own column.
_NOT_GROUPING = ("env", "env.id", "reward", "timing", "seed", "resume", "threads", "device")
_NOT_GROUPING_PREFIXES = ("hydra", "logger", "budget")


def _choices(run_dir: Path) -> dict[str, str]:
    """The run's command-line overrides as ``{key: value}``, without Hydra's ``+``/``~`` prefixes."""
    items = [item for item in saved_overrides(run_dir) if "=" in item]
    return {key.lstrip("+~"): value for key, value in (item.split("=", 1) for item in items)}


def _as_text(value: Any) -> str:
    if isinstance(value, DictConfig):
        value = value.get("name", value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        value = int(value)  # reward.beta=1 and the default 1.0 are one value
    return str(value)


def _today(choices: dict[str, str], key: str) -> str:
    """``key``'s value in today's config composed with these group choices."""
    defaults = compose_defaults(group_overrides(choices))
    return _as_text(None if defaults is None else OmegaConf.select(defaults, key))


def _value(record: RunRecord, key: str) -> str:
    """``key``'s value in the run's resolved config (a config group reads as its ``name``).

    A key the resolved config lacks is a group merged into the root: its choice (e.g.
    ``+experiment=paper``) reads from the run's overrides, and a run that did not choose
    it reads as today's default (``None``).
    """
    value = OmegaConf.select(record.config, key, default=ABSENT)
    if value is not ABSENT:
        return _as_text(value)
    return record.choices[key] if key in record.choices else _today(record.group_choices, key)


def _label(record: RunRecord, keys: list[str]) -> str:
    """``key=value`` for each of ``keys`` whose value is not the default for the run's groups."""
    choices = record.group_choices
    parts = []
    for key in keys:
        value = _value(record, key)
        # the default of a group itself is its choice in the base config, not the run's
        default = _today({k: v for k, v in choices.items() if k != key}, key)
        if value != default:
            parts.append(f"{key}={value}")
    return ", ".join(parts)


def _differing(records: list[RunRecord]) -> list[str]:
    """Overridden keys whose resolved value is not the same in every run."""
    keys = sorted(set().union(*(record.overridden for record in records))) if records else []
    return [key for key in keys if len({_value(record, key) for record in records}) > 1]


#: A group of runs: env id, reward mode, timing, and the overrides that set its runs apart ("" when none).
GroupKey = tuple[str, str, str, str]


def group_runs(records: list[RunRecord]) -> dict[GroupKey, list[RunRecord]]:
    """The runs by env, reward, timing and the overridden keys whose values differ between runs.

    Each group's fourth field is ``key=value, ...`` for those keys where the run's value is
    not the default of its config groups, so runs of one setting form one group whichever
    dirs they sit in (one Hydra multirun dir can hold several groups). A seed found twice in a
    group (a copied run dir, a re-launch that started afresh elsewhere) counts once: the finished
    run is kept, else the one furthest along, else the first found; a warning names the others.

    Example:
        >>> group_runs([])
        {}
    """
    differing = _differing(records)
    groups: dict[GroupKey, list[RunRecord]] = defaultdict(list)
    for record in records:
        groups[(record.env, record.reward, record.timing, _label(record, differing))].append(record)
    return {key: _one_per_seed(key, runs) for key, runs in groups.items()}


def _one_per_seed(key: GroupKey, runs: list[RunRecord]) -> list[RunRecord]:
    def rank(record: RunRecord) -> tuple[bool, int]:
        return record.finished, record.summary["frames"] if record.summary else 0

    kept: dict[int, RunRecord] = {}
    for record in runs:
        if record.seed not in kept or rank(record) > rank(kept[record.seed]):
            kept[record.seed] = record
    left_out = [record for record in runs if kept[record.seed] is not record]
    if left_out:
        log.warning("%s: %d runs repeat a seed another run of the group has and are left out: %s",
                    group_name(key), len(left_out),
                    ", ".join(f"{record.name} (seed {record.seed}; kept {kept[record.seed].name})" for record in left_out))
    return [record for record in runs if kept[record.seed] is record]


def group_name(key: tuple[str, ...]) -> str:
    """A group's key as one line, e.g. ``MountainCar-v0 intrinsic update novelty.stats_window=25600``."""
    return " ".join(filter(None, key))
