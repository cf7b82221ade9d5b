"""The docs stay buildable and their links true: the site (with its API reference from the
docstrings) builds in mkdocs' strict mode, the README fits one screen, every relative link in the
README and docs/ names an existing file (and heading), the results page's summary table reads as the
README's, and the docs' Python examples run."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from test_readme import _table_rows

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# [text](target) outside code; images too. Targets with a scheme (https:, mailto:) are not relative.
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", flags=re.S | re.M)


def _prose(text: str) -> str:
    """The text without fenced code blocks or inline code, where brackets are not links."""
    return re.sub(r"`[^`\n]*`", "", FENCE.sub("", text))


def _anchors(page: Path) -> set[str]:
    """The heading anchors of a markdown page, as GitHub and mkdocs' toc name them."""
    anchors = set()
    for line in FENCE.sub("", page.read_text()).splitlines():
        if line.startswith("#"):
            heading = line.lstrip("#").strip().lower()
            anchors.add(re.sub(r"\s", "-", re.sub(r"[^\w\s-]", "", heading)))
    return anchors


def _relative_links(page: Path) -> list[str]:
    return [target for target in LINK.findall(_prose(page.read_text()))
            if not re.match(r"^[a-z][a-z0-9+.-]*:", target) and not target.startswith("#")]


def test_docs_build_strictly(tmp_path):
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    api = (tmp_path / "api" / "index.html").read_text()
    assert "torchrl_novelty.transforms.NoveltyReward" in api
    assert ":class:`" not in api and ":func:`" not in api and "<code>Trainer</code>" in api  # roles read as code
    assert not (tmp_path / "hooks").exists()


def test_sphinx_roles_read_as_code_in_the_api_reference():
    import importlib.util

    spec = importlib.util.spec_from_file_location("sphinx_roles", ROOT / "docs" / "hooks" / "sphinx_roles.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    plain_roles = module.plain_roles
    assert plain_roles(":data:`~torchrl_novelty.app.rundir.RUN_DIR_FORMAT` = :mod:`torchrl_novelty.app`") == \
        "`RUN_DIR_FORMAT` = `torchrl_novelty.app`"
    assert plain_roles("no role, ``code``") == "no role, ``code``"


def test_readme_fits_one_screen():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the rest belongs in docs/"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_relative_links_name_existing_files(page):
    broken = []
    for target in _relative_links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve()
        if not file.exists():
            broken.append(target)
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(target)
    assert not broken, f"{page.name}: {broken}"


def test_results_summary_reads_as_the_readme_table():
    readme = _table_rows((ROOT / "README.md").read_text(), "## Table 3/4: ours beside the paper")
    results = _table_rows((ROOT / "docs" / "results.md").read_text(), "## Summary: the paper's cells")
    assert [row[:7] for row in results] == readme  # the README's rows are checked against paper_tables.md


def test_docs_python_examples_run(capsys):
    blocks = [block for page in PAGES[1:]
              for block in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)]
    assert blocks
    for block in blocks:
        exec(compile(block, "docs", "exec"), {})
    out = [line for line in capsys.readouterr().out.splitlines() if "[torchrl]" not in line]
    assert out == ["torch.Size([100, 1])", "torch.Size([32, 1])", "{0: 2, 1: 2}"]
