"""The README stays true: its Python example runs, its test command is CI's, and its table of
the paper's cells reads as `paper_tables.md` does."""

import re

from conftest import ROOT


def test_readme_python_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
    # torchrl's logger prints to stdout when a test alone is the first to import it
    out = [line for line in capsys.readouterr().out.splitlines() if "[torchrl]" not in line]
    assert out == ["torch.Size([100, 1])", "torch.Size([32, 1])"]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = next(line for line in readme.splitlines() if line.endswith("python -m pytest"))
    assert test_command in ci


def _table_rows(text: str, heading: str, header: bool = False) -> list[list[str]]:
    """The cells of the first markdown table under ``heading``, the rule left out, the header too unless asked."""
    section = text.split(heading, 1)[1]
    rows = []
    for line in section.splitlines():
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
        elif rows:
            break
    return rows[:1] + rows[2:] if header else rows[2:]


def test_readme_cells_match_paper_tables():
    readme = (ROOT / "README.md").read_text().replace("−", "-")
    tables = (ROOT / "benchmarks" / "results" / "paper_tables.md").read_text()
    columns, *cells = _table_rows(tables, "# Reproduction", header=True)
    measured = {
        (row["env"].split("-v")[0], row["timing"]): (row["success (ours)"], row["success (paper)"], row["score (ours)"])
        for row in (dict(zip(columns, cell)) for cell in cells)
        if row["reward"] == "intrinsic" and row["other overrides"] == "–"
    }
    rows = _table_rows(readme, "## Table 3/4: ours beside the paper")
    assert len(rows) == 7
    for env, timing, success, paper, verdict, score, *_ in rows:
        readme_row = (success, f"{paper} ({verdict})", score)
        assert readme_row == measured[env, timing], f"README row {env} {timing} is stale"
