"""benchmarks/tools/loss_overhead.py: it times ours, plain and a baseline checkout, and writes the table."""

from benchmarks.tools import loss_overhead
from conftest import ROOT


def test_writes_one_row_per_loss_with_the_ratio_to_plain(tmp_path):
    out = tmp_path / "loss.md"
    loss_overhead.main(["--rounds", "1", "--calls", "2", "--baseline", str(ROOT), "--out", str(out)])
    rows = [line for line in out.read_text().splitlines() if line.startswith("| ") and "ms" not in line]
    assert [row.split(" | ")[0] for row in rows] == ["| ours", "| plain", "| baseline"]
    cells = {row.split(" | ")[0][2:]: [float(cell) for cell in row.strip("| ").split(" | ")[1:]] for row in rows}
    plain_both = cells["plain"][1]
    for name, (forward, both, ratio) in cells.items():  # each ratio is its own row's time over plain's
        assert forward > 0 and abs(ratio - both / plain_both) <= 0.005 + 0.01 * both / plain_both, name  # (rounded)
