"""benchmarks/ is a package: its scripts import what they share, never edit the module search path, and
import without running."""

import importlib
import re
from pathlib import Path

import pytest

from conftest import ROOT

SCRIPTS = sorted(path for folder in ("tools", "studies") for path in (ROOT / "benchmarks" / folder).glob("*.py")
                 if path.name != "__init__.py")
#: An edit of the search path: a call that changes the list, or an assignment to it or to a slice of it;
#: matched in the text, so that a child process's script in a string is caught too.
PATH_EDIT = re.compile(r"\bsys\s*\.\s*path\s*(\.\s*(insert|append|extend|remove|pop|clear)\s*\(|\[[^\]]*\]\s*=(?!=)|\+=|=(?!=))")


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def test_every_script_is_a_tool_or_a_study():
    loose = [path.name for path in (ROOT / "benchmarks").glob("*.py") if path.name not in ("__init__.py", "common.py")]
    assert loose == [] and {path.parent.name for path in SCRIPTS} == {"tools", "studies"}


def test_no_file_in_benchmarks_or_tests_edits_the_search_path():
    files = [path for path in (*ROOT.glob("benchmarks/**/*.py"), *ROOT.glob("tests/**/*.py"))
             if path != Path(__file__)]  # this file names the edits it looks for
    edits = [f"{path.relative_to(ROOT)}:{number}: {line.strip()}" for path in files
             for number, line in enumerate(path.read_text().splitlines(), start=1) if PATH_EDIT.search(line)]
    assert edits == []


def test_the_search_path_edits_looked_for_are_the_edits():
    for line in ("sys.path.insert(0, str(ROOT))", "sys.path.append(p)", "sys.path[:0] = [p]", "sys.path += [p]",
                 "sys.path = [p]", "    sys.path.insert(0, {bench!r})"):
        assert PATH_EDIT.search(line), line
    for line in ("print(sys.path)", "if p in sys.path:", "sys.path == before", "# first on sys.path: the root"):
        assert not PATH_EDIT.search(line), line


def test_benchmarks_is_this_repos_package():
    # torchrl's wheel installs a top-level ``benchmarks`` namespace of its own: ours must shadow it
    assert importlib.import_module("benchmarks").__file__ == str(ROOT / "benchmarks" / "__init__.py")


@pytest.mark.parametrize("path", SCRIPTS, ids=_module_name)
def test_each_script_imports_without_running(path, capsys):
    module = importlib.import_module(_module_name(path))
    assert callable(module.main) and 'if __name__ == "__main__":' in path.read_text()
    assert capsys.readouterr() == ("", "")
