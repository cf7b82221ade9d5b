"""Seeds trained by today's Trainer beside the committed runs of the same seeds, seed by seed (issue: many agents).

The committed cells under ``benchmarks/results/runs/`` were trained one seed per process by
earlier versions of the loop. Retrained as one list of seeds in one process
(``python run.py ... 'seeds=${range:0,20}' slots=1``), each seed's outcome and its
``metrics.csv`` are compared with the committed run's: the episodes and frames to solve, and
whether every training column (all but ``intrinsic_score``) of every episode is the same.
``intrinsic_score`` is compared apart: with ``timing=update`` its definition changed on
2026-12-14 (an episode's next states scored in one batch by the detector as it is when the
episode ends, instead of step by step in the env), after most committed runs were made.

Example (from the repo root; each pair is ``COMMITTED_CELL_DIR=TRAINER_LAUNCH_DIR``):
    python -m benchmarks.studies.trainer_paired \\
        benchmarks/results/runs/acrobot-intrinsic-update=runs/acrobot-paired
"""

from __future__ import annotations

import argparse
import csv
import shlex
from pathlib import Path

from benchmarks.common import RESULTS
from benchmarks.studies.same_seeds import paired
from torchrl_novelty.analysis.report import wilson_interval
from torchrl_novelty.analysis.runs import RunRecord, collect_runs
from torchrl_novelty.app.rundir import OVERRIDES_FILE, saved_overrides

OUT = RESULTS / "trainer_paired.md"

#: The metrics column computed differently since the committed ``timing=update`` runs were made.
DIAGNOSTIC = "intrinsic_score"


def outcome(record: RunRecord | None) -> str:
    """Episodes and frames to solve, ``–`` finished unsolved, ``…`` unfinished, blank when not run.

    Example:
        >>> outcome(None)
        ''
    """
    if record is None:
        return ""
    if not record.finished:
        return "…"
    summary = record.summary
    return f"{summary['episodes']} ({summary['frames']})" if summary["solved"] else "–"


def compare_metrics(first: Path, second: Path) -> tuple[int, bool, bool]:
    """Episodes both ``metrics.csv`` files hold, and whether on those episodes their training columns
    agree and their ``intrinsic_score`` does.

    Example:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> _ = (folder / "a.csv").write_text("episode,score,intrinsic_score\\n1,-200.0,3.5\\n2,-200.0,0.0\\n")
        >>> _ = (folder / "b.csv").write_text("episode,score,intrinsic_score\\n1,-200.0,3.25\\n")
        >>> compare_metrics(folder / "a.csv", folder / "b.csv")
        (1, True, False)
    """
    with open(first, newline="") as a, open(second, newline="") as b:
        rows = list(zip(csv.DictReader(a), csv.DictReader(b)))
    training = [key for key in (rows[0][0] if rows else {}) if key != DIAGNOSTIC]
    same = all(x[key] == y.get(key) for x, y in rows for key in training)
    same_diagnostic = all(x.get(DIAGNOSTIC) == y.get(DIAGNOSTIC) for x, y in rows)
    return len(rows), same, same_diagnostic


def _rate(k: int, n: int) -> str:
    low, high = wilson_interval(k, n)
    return f"{k}/{n} [{100 * low:.0f}, {100 * high:.0f}]%" if n else "–"


def section(committed_dir: Path, trainer_dir: Path) -> list[str]:
    """Markdown lines for one cell: a row per seed the Trainer ran, and the paired success rates."""
    committed = {record.seed: record for record in collect_runs([committed_dir])}
    trained = {record.seed: record for record in collect_runs([trainer_dir])}
    seeds = sorted(seed for seed in trained if seed in committed)
    launch = " ".join(map(shlex.quote, saved_overrides(trainer_dir))) if (trainer_dir / OVERRIDES_FILE).is_file() else "?"
    lines = [f"## {committed_dir.name}", "",
             f"Committed: `{committed_dir}`; the Trainer's: `{trainer_dir}`, trained by `python run.py {launch}`. "
             "Episodes (frames) to solve; the columns compared on the episodes both runs hold.", "",
             "| seed | committed | Trainer | episodes compared | training columns the same | "
             f"`{DIAGNOSTIC}` the same |", "|---|---|---|---|---|---|"]
    identical = 0
    for seed in seeds:
        shared, same, same_diagnostic = compare_metrics(committed[seed].path / "metrics.csv",
                                                        trained[seed].path / "metrics.csv")
        whole = committed[seed].finished and trained[seed].finished and \
            committed[seed].summary["episodes"] == trained[seed].summary["episodes"] == shared
        identical += same and whole
        lines.append(f"| {seed} | {outcome(committed[seed])} | {outcome(trained[seed])} | {shared} | "
                     f"{'yes' if same else 'no'} | {'yes' if same_diagnostic else 'no'} |")
    c = paired({seed: committed[seed] for seed in seeds}, {seed: trained[seed] for seed in seeds})
    lines += ["", f"On the {c['shared']} seeds both finished, each pair within the smaller of its two budgets: "
              f"solved (95% Wilson) committed {_rate(c['both'] + c['only_baseline'], c['shared'])}, the Trainer "
              f"{_rate(c['both'] + c['only_other'], c['shared'])}; both {c['both']}, only the committed run "
              f"{c['only_baseline']}, only the Trainer's {c['only_other']}, neither {c['neither']} (sign test "
              f"p = {c['p']:.3g}). Whole runs with every training column of every episode the same: {identical}.",
              ""]
    return lines


def _pair(text: str) -> tuple[Path, Path]:
    committed, sep, trainer = text.partition("=")
    if not sep or not committed or not trainer:
        raise argparse.ArgumentTypeError(f"expected COMMITTED_CELL_DIR=TRAINER_LAUNCH_DIR, got {text!r}")
    return Path(committed), Path(trainer)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", type=_pair, help="COMMITTED_CELL_DIR=TRAINER_LAUNCH_DIR")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    for committed, trainer in args.pairs:
        for folder in (committed, trainer):
            if not folder.is_dir():
                parser.error(f"{folder} is not a directory")
    lines = ["# Today's Trainer against the committed runs, seed by seed", "",
             "Command: `python -m benchmarks.studies.trainer_paired "
             + " ".join(f"{c}={t}" for c, t in args.pairs) + "`.", ""]
    for committed, trainer in args.pairs:
        lines += section(committed, trainer)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
