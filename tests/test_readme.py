"""The README's Python example runs as written."""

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
