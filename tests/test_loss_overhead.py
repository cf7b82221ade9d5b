"""benchmarks/loss_overhead.py: it times ours, plain and a baseline checkout, and writes the table."""

import importlib.util

from conftest import ROOT


def test_writes_one_row_per_loss_with_the_ratio_to_plain(tmp_path):
    spec = importlib.util.spec_from_file_location("loss_overhead", ROOT / "benchmarks" / "loss_overhead.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "loss.md"
    module.main(["--rounds", "1", "--calls", "2", "--baseline", str(ROOT), "--out", str(out)])
    rows = [line for line in out.read_text().splitlines() if line.startswith("| ") and "ms" not in line]
    assert [row.split(" | ")[0] for row in rows] == ["| ours", "| plain", "| baseline"]
    assert rows[1].endswith("| 1.00 |")
