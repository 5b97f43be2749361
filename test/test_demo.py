"""``regtr-demo`` (README command 1) end to end: the node with the bundled weights, live over DDS, on a
bundled pair bag; one table row per ground-truth pair."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest.importorskip("rclpy")


def test_demo_replays_a_bag_into_the_node_and_prints_the_table(repo_root: Path, tmp_path: Path, capsys):
    from regtr_ros.cli import demo
    from regtr_ros.live import LARGE_DATA_PROFILE

    assert demo.main(["--bag", str(repo_root / "bags" / "synthetic_pairs"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "weights: bundled" in out and "bag synthetic_pairs: node handled 6 pairs" in out
    rows = [line for line in out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == 6 and all("no answer" not in r for r in rows)
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert all(c[2] in ("accepted", "rejected") and c[3] in ("network", "network+search", "network+rescale", "network+turn", "fpfh_sc2") for c in cells)
    assert all(c[4] != "nan" and c[5] != "nan" for c in cells)  # refused pairs too: the error of the refused pose
    assert (tmp_path / "demo_table.md").read_text().count("| pair |") == 1
    assert (tmp_path / "synthetic_pairs_outputs" / "metadata.yaml").is_file()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(LARGE_DATA_PROFILE)  # for the node and the player


def test_demo_reports_a_missing_bag(tmp_path: Path, capsys):
    from regtr_ros.cli import demo

    assert demo.main(["--bag", str(tmp_path / "nope")]) == 1
    assert "not found" in capsys.readouterr().err
