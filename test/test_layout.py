"""The package layout of docs/DESIGN.md holds: regtr_core imports neither msg_tools nor regtr_ros, its inference
package nothing of training or the CLIs, no library module (nor benchmark script) imports a CLI module, and the
benchmarks run the algorithms from regtr_core."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names, at any depth of the file)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _files(folder: str) -> list[Path]:
    return sorted((REPO / folder).rglob("*.py"))


def test_regtr_core_imports_neither_msg_tools_nor_regtr_ros():
    for path in _files("regtr_core"):
        bad = {m for m in imported_modules(path) if m.split(".")[0] in ("msg_tools", "regtr_ros")}
        assert not bad, (path, bad)


def test_inference_needs_no_training_and_no_cli():
    for path in _files("regtr_core/inference"):
        bad = {m for m in imported_modules(path) if m.startswith(("regtr_core.training", "regtr_core.cli"))}
        assert not bad, (path, bad)


def test_no_cli_module_is_imported_as_a_library():
    for path in [*_files("regtr_core"), *_files("regtr_ros"), *_files("msg_tools"), *_files("benchmarks")]:
        if "cli" in path.relative_to(REPO).parts:
            continue
        bad = {m for m in imported_modules(path) if ".cli." in f".{m}." and m.split(".")[-1] != "cli"}
        assert not bad, (path, bad)


def test_benchmarks_run_the_algorithms_from_regtr_core():
    for path in _files("benchmarks"):
        assert not any(m.startswith("regtr_ros.pipeline") for m in imported_modules(path)), path
