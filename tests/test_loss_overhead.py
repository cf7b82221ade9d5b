"""benchmarks/loss_overhead.py: it times ours, plain and a baseline checkout, and writes the table."""

from conftest import ROOT, load_script


def test_writes_one_row_per_loss_with_the_ratio_to_plain(tmp_path):
    module = load_script(ROOT / "benchmarks" / "loss_overhead.py")
    out = tmp_path / "loss.md"
    module.main(["--rounds", "1", "--calls", "2", "--baseline", str(ROOT), "--out", str(out)])
    rows = [line for line in out.read_text().splitlines() if line.startswith("| ") and "ms" not in line]
    assert [row.split(" | ")[0] for row in rows] == ["| ours", "| plain", "| baseline"]
    assert rows[1].endswith("| 1.00 |")
