"""The user documentation: a short README that says what the project is first and keeps the two commands CI runs,
one results document whose generated sections the result scripts rewrite, and no link to a removed document."""
from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
COMMANDS = ("bash scripts/demo.sh    # 1. install everything into .venv, run the registrar node on the bundled "
            "weights + bundled bag",
            "bash scripts/test.sh    # 2. install everything into .venv, run the test suite (what CI runs)")


def _results_script():
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location("make_results", REPO / "benchmarks" / "make_results.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(REPO / "benchmarks"))


def test_readme_is_short_and_says_what_it_is_first():
    text = (REPO / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 150
    assert "registration for ROS 2" in " ".join(lines[:4])
    assert all(command in text for command in COMMANDS)
    assert text.count("<!-- results:begin -->") == 1 and text.count("<!-- results:end -->") == 1
    assert "```python" in text and "ros2 run regtr_ros registrar" in text


def test_one_results_document_with_the_generated_sections():
    results = (REPO / "docs" / "RESULTS.md").read_text()
    script = _results_script()
    assert results.count(script.EVAL_BEGIN) == 1 and results.count(script.EVAL_END) == 1
    assert results.count("<!-- odometry:begin -->") == 1 and results.count("<!-- odometry:end -->") == 1
    removed = ("RESULTS_EVAL.md", "RESULTS_3DMATCH_REAL.md", "ODOMETRY_RESULTS.md", "README_RESULTS.md")
    assert not any((REPO / "docs" / name).exists() for name in removed)
    for doc in [REPO / "README.md", *(REPO / "docs").glob("*.md"), *(REPO / "benchmarks").glob("*.py")]:
        assert not any(name in doc.read_text() for name in removed), doc


def test_result_scripts_rewrite_only_their_section(tmp_path):
    script = _results_script()
    doc = tmp_path / "RESULTS.md"
    doc.write_text(f"# Results\nkept\n{script.EVAL_BEGIN}\nold\n{script.EVAL_END}\nalso kept\n")
    script.replace_between(doc, script.demote("# Evaluation results (generated)\n\n## Bag\n"), script.EVAL_BEGIN,
                           script.EVAL_END)
    text = doc.read_text()
    assert "old" not in text and "kept\n" in text and text.endswith("also kept\n")
    assert re.search(r"^## Evaluation results \(generated\)$", text, re.M) and "\n### Bag\n" in text
