"""Smoke runs of the committed benchmark scripts (their figures live in docs/; here only that they run
and print their tables — no timing is asserted)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_inference_prints_stages_and_arithmetic_floor(shared_dir, tmp_path, capsys):
    bench = load_script("bench_inference")
    if not bench.DATA.is_dir():
        pytest.skip("shared conformance data not found")
    bench.main(["--configs", "modelnet", "--runs", "1", "--warmup", "0", "--repeat", "1",
                "--weights-dir", str(tmp_path), "--threads", "1"])
    out = capsys.readouterr().out
    assert "| modelnet | modelnet 2_0->2_1 | 717 / 717 |" in out
    floor = [line for line in out.splitlines() if line.startswith("| modelnet |") and line.count("|") == 7]
    assert len(floor) == 2  # one arithmetic-floor row per pair
    gflop = float(floor[0].split("|")[3])
    assert 25.0 < gflop < 50.0  # ModelNet preset: ~32-38 GFLOP per call


def test_bench_real_stages_prints_one_row_of_stage_medians(shared_dir, capsys):
    bench = load_script("bench_real_stages")
    if not (shared_dir / "data" / "3dmatch_real").is_dir():
        pytest.skip("shared 3dmatch_real data not found")
    assert bench.main(["--shared", str(shared_dir), "--pairs", "2", "--threads", "1"]) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert table[0].split("|")[1:-1] == [f" {c} " for c in (*bench.STAGES, "call")]
    medians = dict(zip((*bench.STAGES, "call"), map(float, table[2].split("|")[1:-1])))
    assert min(medians.values()) >= 0.0 and medians["call"] >= medians["total"] > medians["backbone"] > 0.0


def test_bench_real_stages_refuses_missing_data_and_no_pairs(tmp_path, capsys):
    bench = load_script("bench_real_stages")
    with pytest.raises(SystemExit) as missing:
        bench.main(["--shared", str(tmp_path)])
    assert missing.value.code == 2 and "is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as none:
        bench.main(["--pairs", "0"])
    assert none.value.code == 2 and "--pairs must be at least 1" in capsys.readouterr().err


def test_targets_table_says_which_of_issue_24s_musts_hold():
    make_results = load_script("make_results")

    def summary(recall: float, ms: float, precision: float = float("nan"), correct: float = float("nan")) -> dict:
        return {"registration_recall": recall, "time_ms_median": ms,
                "acceptance": {"precision": precision, "recall": correct,
                               "accepted_by_source": {"fpfh_ransac": 3, "network": 40}}}

    table = make_results.targets_table({
        "3DMatch": {"regtr": summary(0.9, 300, 0.97, 0.9), "regtr_network": summary(0.8, 150),
                    "fpfh_ransac": summary(0.85, 3000)},
        "3DLoMatch": {"regtr": summary(0.3, 1200, 0.99, 0.7), "regtr_network": summary(0.2, 150),
                      "fpfh_ransac": summary(0.25, 9000)}})
    assert ("| 3DMatch | **90.0 %** | 80.0 % | 85.0 % | 300 / 3000 ms (0.10) | 97.0 % / 90.0 % | 3 fpfh_ransac, "
            "40 network |") in table
    assert "| 3DMatch: RR ≥ FPFH + RANSAC's and ≥ 85 % | yes |" in table
    assert "| 3DLoMatch: RR ≥ FPFH + RANSAC's and ≥ 35 % | **no** |" in table
    assert "| 3DLoMatch: acceptance precision ≥ 95 % at recall ≥ 85 % | **no** |" in table


def test_lidar_targets_table_says_which_of_issue_25s_musts_hold():
    """One row per draw and one for all draws, whose pairs together decide the recall and precision musts."""
    make_results = load_script("make_results")

    def summary(pairs: int, successes: int, ms: float, rre: float = 0.1, rte: float = 0.05, accepted: int = 0,
                precision: float = float("nan"), correct: float = float("nan")) -> dict:
        return {"sequence": "seq", "min_distance_m": 10.0, "max_distance_m": 30.0, "pairs_drawn": 100,
                "pairs_evaluated": pairs, "recall": successes / pairs, "successes": successes, "rre_deg_median": rre,
                "rte_m_median": rte, "time_ms_median": ms,
                "acceptance": {"accepted": accepted, "precision": precision, "recall": correct,
                               "correct_by_source": {"network+search": round(accepted * precision) if accepted else 0}}}

    table = make_results.lidar_targets_table({
        0: {"regtr": summary(36, 33, 1222, 0.142, 0.036, 30, 1.0, 30 / 33), "fpfh_ransac": summary(36, 0, 8126)},
        1: {"regtr": summary(64, 62, 1500, 0.15, 0.04, 50, 0.98, 49 / 62), "fpfh_ransac": summary(64, 2, 9000)}})
    assert ("| seed 0 (36 of 100 drawn) | 36 | **91.7 %** | 0.14° / 3.6 cm | 1222 ms | 0.0 % | 8126 ms (0.15) | "
            "100.0 % / 90.9 % |") in table
    assert "| all draws | 100 | **95.0 %** | | | 2.0 % | | 98.8 % / 83.2 % |" in table
    assert "| RR ≥ 95 % and above FPFH + RANSAC's (all draws) | yes |" in table
    assert "| median RTE ≤ 10 cm and RRE ≤ 0.3° of the successes (each draw) | yes |" in table
    assert "| median latency ≤ 1/5 of FPFH + RANSAC's (each draw) | yes |" in table
    assert "| acceptance precision ≥ 98 % (all draws) | yes |" in table
    slow = make_results.lidar_targets_table({0: {"regtr": summary(36, 35, 2000, accepted=30, precision=0.9),
                                                 "fpfh_ransac": summary(36, 0, 8000)}})
    assert "| median latency ≤ 1/5 of FPFH + RANSAC's (each draw) | **no** |" in slow
    assert "| acceptance precision ≥ 98 % (all draws) | **no** |" in slow


def test_eval_search_dev_prints_each_variant_per_set_and_a_figure(shared_dir, tmp_path, capsys, monkeypatch):
    """One synthetic street pair and the first Livox pairs, each registered by the shipped search and with two of
    its choices undone; the shipped settings are restored afterwards."""
    import regtr_core.inference.refine as refine

    if not (shared_dir / "data" / "lidar_keyframes").is_dir():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    script = load_script("eval_search_dev")
    figure = tmp_path / "search.png"
    monkeypatch.setattr("sys.argv", ["eval_search_dev", "--draw", "1600000:1", "--sequence", "HKU_2_bag",
                                     "--limit", "3", "--variant", "empty runs scored", "--variant",
                                     "no near-tie choice", "--figure", str(figure)])
    shipped = refine.MAX_NEAR_TIES, refine.run_score
    assert script.main() == 0
    out = capsys.readouterr().out
    assert "| set | pairs | shipped | empty runs scored | no near-tie choice |" in out
    rows = [line for line in out.splitlines() if line.startswith("| synthetic") or line.startswith("| HKU_2")]
    assert len(rows) == 2 and rows[0].split("|")[2].strip() == "1", rows
    assert figure.is_file() and (refine.MAX_NEAR_TIES, refine.run_score) == shipped


def test_eval_lidar_keyframes_prints_the_step_score_and_the_trajectory_errors(shared_dir, capsys, monkeypatch):
    """The first keyframes of one Livox sequence through the default odometry: one row with the verified steps, the
    ATE and the error from keyframe 0 against the sequence's poses (a few centimetres here, well under 0.5 m)."""
    if not (shared_dir / "data" / "lidar_keyframes").is_dir():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    script = load_script("eval_lidar_keyframes")
    monkeypatch.setattr("sys.argv", ["eval_lidar_keyframes", "--scans", "8", "HKU_MB_2020-09-20-13-34-51_bag"])
    assert script.main() == 0
    out = capsys.readouterr().out
    assert "| ATE m | max error from keyframe 0 m |" in out
    cells = [line for line in out.splitlines() if line.startswith("| HKU_MB")][0].strip("|").split("|")
    assert len(cells) == 9 and cells[1].strip() == "8", cells
    assert 0.0 <= float(cells[6]) < 0.5 and 0.0 <= float(cells[7]) < 0.5, cells


def test_select_rgbd_step_draws_each_run_against_its_step(tmp_path):
    import matplotlib.image

    select = load_script("select_rgbd_step")
    path = tmp_path / "steps.png"
    select.plot_by_step({"rgbd": 87, "shift-2000": 79, "shift-4000": 86, "views-2000": 83}, 211, path)
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100


def small_calibration(monkeypatch):
    """calibrate_pair_acceptance with a grid of two rules (fitness 0.3 or 0.2, every other test off)."""
    calibrate = load_script("calibrate_pair_acceptance")
    for grid, values in (("FITNESS_GRID", (0.3, 0.2)), ("RMS_GRID", (1.0,)), ("FREE_SPACE_GRID", (1.0,)),
                         ("CONDITIONING_GRID", (0.0,)), ("AGREED_FITNESS_GRID", (0.2,)),
                         ("AGREED_CONDITIONING_GRID", (0.0,)), ("CONFIRMED_RMS_GRID", (0.0,))):
        monkeypatch.setattr(calibrate, grid, values)
    return calibrate


def evidence_row(correct: bool, fitness: float) -> dict:
    return {"set": "scene", "benchmark": "3DMatch", "pair": "1->0", "correct": correct, "fitness": fitness,
            "inlier_rms_ratio": 0.4, "free_space_violation": 0.0, "translation_conditioning": 0.5, "seeds_agree": 0.0,
            "reverse_agrees": 0.0}


#: fitness 0.25 separates right from wrong poses: 0.2 accepts a wrong one, 0.3 refuses two right ones
SEPARABLE_ROWS = [evidence_row(True, 0.5)] * 8 + [evidence_row(True, 0.25)] * 2 + [evidence_row(False, 0.22)]


def test_calibrate_pair_acceptance_chooses_prints_and_writes_a_rule(tmp_path, monkeypatch):
    import torch

    calibrate = small_calibration(monkeypatch)
    rows = SEPARABLE_ROWS
    rule = calibrate.choose_rule(rows, 0.95)
    assert rule["min_fitness"] == 0.3 and calibrate.rates(rows, rule)["recall"] == 0.8
    text = calibrate.describe(rule)  # the rule the grids choose, without the rival margin chosen elsewhere
    assert text.startswith("min_fitness 0.30, max_inlier_rms 1.00") and "min_rival_margin" not in text
    path = tmp_path / "model.pth"
    torch.save({"state_dict": {}, "metadata": {"acceptance": {"min_rival_margin": 0.05}}}, path)
    calibrate.write_acceptance(path, rule)
    written = torch.load(path, weights_only=True)["metadata"]["acceptance"]
    assert written == {**rule, "min_rival_margin": 0.05}


def test_calibrate_pair_acceptance_writes_a_candidates_rule_into_the_candidate(tmp_path, monkeypatch, capsys):
    import csv
    import hashlib

    import torch

    calibrate = small_calibration(monkeypatch)
    for name in ("rgbd_val.csv", "rgbd_train.csv"):  # cached evidence: no pair is registered
        with (tmp_path / name).open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(SEPARABLE_ROWS[0]))
            writer.writeheader()
            writer.writerows(SEPARABLE_ROWS)
    bundled = calibrate.PROFILES["rgbd"]
    before = hashlib.sha256(bundled.read_bytes()).hexdigest()
    candidate = tmp_path / "candidate.pth"
    candidate.write_bytes(bundled.read_bytes())
    assert calibrate.main(["--rgbd-checkpoint", str(candidate), "--rgbd-only", "--write", "--cache", str(tmp_path),
                           "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rgbd: min_fitness 0.30" in out and "lidar:" not in out and "LiDAR keyframes (k, k+2)" not in out
    assert "the bundled model's rgbd rule (min_fitness 0.25" in out  # the rule stored in rgbd.pth
    written = torch.load(candidate, weights_only=True)["metadata"]["acceptance"]
    assert written["min_fitness"] == 0.3 and written["max_inlier_rms"] == 1.0
    assert hashlib.sha256(bundled.read_bytes()).hexdigest() == before  # the bundled model is left alone


def test_select_lidar_step_gives_a_checkpoint_without_thresholds_those_of_another(tmp_path):
    import torch

    from regtr_core.inference.profiles import LIDAR, PROFILES

    select = load_script("select_lidar_step")
    bundled = PROFILES[LIDAR]
    ckpt = torch.load(bundled, map_location="cpu", weights_only=True)
    ckpt["metadata"].pop("acceptance")
    bare = tmp_path / "bare.pth"
    torch.save(ckpt, bare)
    with pytest.raises(ValueError, match="stores no acceptance thresholds"):
        select.with_acceptance(bare, bare)
    select.with_acceptance(bare, bundled)
    assert select.stored_acceptance(bare) == select.stored_acceptance(bundled) != {}
