"""benchmarks/tools/phases.py: every phase of both loops is timed, through a callback of our training loop."""

from benchmarks.tools import phases


def test_each_phase_of_both_loops_gets_time_and_the_table_sums_them(tmp_path):
    out = tmp_path / "phases.md"
    phases.main(["--frames", "300", "--rounds", "1", "--out", str(out)])
    rows = {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in out.read_text().splitlines()
            if line.startswith("| ") and "ms |" not in line}
    assert list(rows) == [*phases.PHASES, "**total**"]
    plain_free = {"loop rest"}  # the plain loop folds its bookkeeping into the phases it marks
    for phase in phases.PHASES:
        ours, plain = float(rows[phase][0]), float(rows[phase][1])
        assert ours > 0, phase
        assert plain > 0 or phase in plain_free, phase
    total = float(rows["**total**"][0])
    assert abs(total - sum(float(rows[phase][0]) for phase in phases.PHASES)) < 0.01
