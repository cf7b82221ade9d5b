"""The package's three layers: the library (``torchrl_novelty/*.py``), the app (``app/``), the analysis
(``analysis/``); each imports only the layers below it, and the library none of the app's dependencies."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_novelty"
LIBRARY = sorted(PACKAGE.glob("*.py"))
APP = sorted((PACKAGE / "app").glob("*.py"))
#: What only the app and the analysis may use: the base install does not have them.
APP_DEPENDENCIES = ("hydra", "omegaconf", "gymnasium", "tqdm", "matplotlib", "sklearn")


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth of the file (a function's deferred import too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
    return names


def _offending(paths: list[Path], prefixes: tuple[str, ...]) -> dict[str, list[str]]:
    """``{file name: [the modules it imports that start with one of prefixes]}``, for the files that do."""
    found = {path.name: sorted(name for name in _imports(path) if name == prefixes or name.startswith(prefixes)
                               or name.split(".")[0] in prefixes) for path in paths}
    return {name: modules for name, modules in found.items() if modules}


def test_the_library_imports_neither_the_app_nor_the_analysis_nor_their_dependencies():
    assert LIBRARY and _offending(LIBRARY, ("torchrl_novelty.app", "torchrl_novelty.analysis", *APP_DEPENDENCIES)) == {}


def test_the_app_does_not_import_the_analysis():
    assert APP and _offending(APP, ("torchrl_novelty.analysis",)) == {}


def test_the_layer_check_sees_a_deferred_import(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from torchrl_novelty.analysis.runs import collect_runs\n")
    assert _offending([module], ("torchrl_novelty.analysis",)) == {
        "m.py": ["torchrl_novelty.analysis.runs", "torchrl_novelty.analysis.runs.collect_runs"]}


def test_the_library_imports_without_the_apps_dependencies():
    modules = ["torchrl_novelty", *(f"torchrl_novelty.{path.stem}" for path in LIBRARY if path.stem != "__init__")]
    blocked = "; ".join(f"sys.modules[{name!r}] = None" for name in APP_DEPENDENCIES)  # import fails
    code = f"import sys; {blocked}; import {', '.join(modules)}"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1]
