"""Produce the evaluation section of docs/RESULTS.md, docs/figures/eval_*.png and the README's results table.

    .venv/bin/python benchmarks/make_results.py [--checkpoint CK --config C] [--modelnet-limit 20]
                                                [--work /tmp/regtr_results] [--shared ../shared]

Runs, each as its own process (progress bars on stderr):
1. ``regtr-compare`` with regtr, fpfh_ransac, icp, gicp (and kiss_icp in odometry mode) on the bundled
   bags: bags/3dmatch_demo and bags/synthetic_pairs (pair mode, GT topic /ground_truth) and
   bags/synthetic_sequence (odometry mode, GT from /tf); its per-method folders hold the full
   ``regtr-eval`` reports (REGTR runs once per bag);
2. ``regtr-benchmark 3dmatch --method regtr,regtr_network,fpfh_ransac`` (interleaved pair by pair: the node's pair
   mode, the network alone, FPFH + RANSAC at the literature's settings) on the two real test scenes of
   ``../shared/data/3dmatch_real`` (3DMatch and 3DLoMatch protocols; scenes no model was trained on), and from them
   the table of issue #24's targets (:func:`targets_table`: recall, latency ratio, acceptance precision / recall);
3. ``regtr-benchmark lidar --method regtr,fpfh_ransac`` (interleaved) on the Ouster keyframes of
   ``lidar_keyframes/new_Riverside02_bag_281`` (no model was trained on them): pairs 10-30 m apart, the source under a
   uniform random yaw, two draws (``LIDAR_DRAWS``), and from them the table of issue #25's targets
   (:func:`lidar_targets_table`);
4. ``regtr-compare`` on the shared ModelNet airplane shapes (partial 0.7 and 0.5, first
   ``--modelnet-limit`` test shapes; airplane is one of REGTR's *training* categories).
Every number in the generated text comes from the tools' summary.json / comparison.json files: the section between
the ``eval`` markers of docs/RESULTS.md and the README table between its results markers. Default weights: the
bundled checkpoint.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Optional

REPO = Path(__file__).resolve().parents[1]
PAIR_METHODS = "regtr,fpfh_ransac,icp,gicp"
REAL_METHODS = "regtr,regtr_network,fpfh_ransac"
LIDAR_METHODS, LIDAR_SEQUENCE = "regtr,fpfh_ransac", "new_Riverside02_bag_281"
#: (seed, pairs drawn) of each LiDAR pair draw: the first one reported, then a larger one
LIDAR_DRAWS = ((0, 100), (1, 200))
ODOM_METHODS = "regtr,fpfh_ransac,icp,gicp,kiss_icp"


def run_tool(module: str, args: list[str], env: dict[str, str]) -> None:
    """Run ``python -m module args`` from the repository root; raise on failure."""
    cmd = [sys.executable, "-m", module, *args]
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, cwd=REPO, env=env, check=True)


def load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def machine() -> str:
    """One line describing this machine and software."""
    import torch

    return (f"{platform.platform()}, {os.cpu_count()} CPU cores ({platform.processor() or platform.machine()}), "
            f"Python {platform.python_version()}, torch {torch.__version__} (CPU, 2 threads)")


def figure(src: Path, name: str, figures: Path) -> str:
    """Copy a tool's PNG to <figures>/eval_<name>.png; returns its Markdown image link (relative to docs)."""
    if not src.is_file():
        return f"*(figure {src.name} not produced)*"
    figures.mkdir(parents=True, exist_ok=True)
    dst = figures / f"eval_{name}.png"
    shutil.copyfile(src, dst)
    return f"![{name}](figures/{dst.name})"


def strip_title(markdown: str) -> str:
    """Drop a tool report's first-level title (the section heading replaces it)."""
    lines = markdown.splitlines()
    return "\n".join(lines[1:] if lines and lines[0].startswith("# ") else lines).strip() + "\n"


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", help="REGTR weights (default: the bundled checkpoint)")
    parser.add_argument("--config", help="preset / yaml for an official-layout checkpoint")
    parser.add_argument("--shared", type=Path, default=Path(os.environ.get("REGTR_SHARED", REPO.parent / "shared")))
    parser.add_argument("--work", type=Path, default=Path("/tmp/regtr_results"), help="raw tool outputs")
    parser.add_argument("--modelnet-limit", type=int, default=20)
    parser.add_argument("--docs", type=Path, default=REPO / "docs", help="where the Markdown files go")
    parser.add_argument("--max-points", type=int, default=20000,
                        help="node parameter max_points for the bags (e.g. 5000 for a quicker CPU run)")
    args = parser.parse_args(argv)

    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="2")
    model = (["--checkpoint", str(args.checkpoint)] if args.checkpoint else []) + \
            (["--config", args.config] if args.config else []) + ["--device", "cpu", "-p", "num_threads=2"]
    bench_model = [a for a in model if a not in ("-p", "num_threads=2")]
    work, docs = args.work, args.docs
    figures = docs / "figures"
    if work.exists():
        shutil.rmtree(work)
    started = time.time()
    bags = [("3dmatch_demo", "pair", ["--gt-topic", "/ground_truth"]),
            ("synthetic_pairs", "pair", ["--gt-topic", "/ground_truth"]),
            ("synthetic_sequence", "odometry", ["--gt-tf"])]
    sections, readme_rows, real_summaries = [], [], {}
    for bag, mode, gt in bags:
        path = REPO / "bags" / bag
        if not path.exists():
            print(f"skipping missing bag {path}", file=sys.stderr)
            continue
        common = [str(path), "--mode", mode, *gt, "-p", f"input.max_points={args.max_points}"]
        run_tool("regtr_ros.cli.compare", [*common, *model, "--methods", ODOM_METHODS if mode == "odometry"
                                           else PAIR_METHODS, "--out", str(work / "compare" / bag)], env)
        cmp = work / "compare" / bag
        ev = cmp / "regtr"  # regtr-compare writes each method's regtr-eval report (same runner and scoring)
        figs = [figure(ev / "error_cdf.png", f"{bag}_errors", figures),
                figure(ev / "latency.png", f"{bag}_latency", figures),
                figure(cmp / "comparison_bars.png", f"{bag}_compare_bars", figures),
                figure(cmp / "comparison_cdf.png", f"{bag}_compare_cdf", figures)]
        if mode == "pair":
            figs.append(figure(ev / "correspondence_errors.png", f"{bag}_correspondences", figures))
        else:
            figs += [figure(ev / "trajectory.png", f"{bag}_trajectory", figures),
                     figure(cmp / "comparison_trajectory.png", f"{bag}_compare_trajectory", figures)]
        methods = ODOM_METHODS if mode == "odometry" else PAIR_METHODS
        sections.append(f"## Bag `bags/{bag}` ({mode} mode)\n\n"
                        f"Command: `regtr-compare bags/{bag} --mode {mode} {' '.join(gt)} "
                        f"-p input.max_points={args.max_points} --methods {methods} --out DIR`. Its `DIR/regtr/` report "
                        "is what `regtr-eval` writes for the same options (same runner, scoring and files).\n\n### REGTR (regtr-eval report)\n\n"
                        + strip_title((ev / "summary.md").read_text())
                        + "\n### regtr-compare\n\n" + strip_title((cmp / "comparison.md").read_text())
                        + "\n" + "\n".join(figs) + "\n")
        readme_rows.append((f"bag {bag} ({mode})", load(cmp / "comparison.json")["methods"]))

    real = args.shared / "data" / "3dmatch_real"
    for bench in ("3DMatch", "3DLoMatch"):
        if not real.is_dir():
            break
        out = work / "real3dmatch" / bench
        run_tool("regtr_core.cli.benchmark", ["3dmatch", "--root", str(real), "--benchmark", bench, "--scenes", "test",
                                              "--method", REAL_METHODS, "--threads", "2", *bench_model,
                                              "--out", str(out)], env)
        table = []
        for method in REAL_METHODS.split(","):
            summary = load(out / method / "summary.json")
            real_summaries.setdefault(bench, {})[method] = summary
            table.append({"method": method, "success_rate": summary["registration_recall"],
                          "time_ms_median": summary["time_ms_median"],
                          "markdown": (out / method / "summary.md").read_text()})
        per_method = "".join(f"\n#### {row['method']}\n\n" + strip_title(row["markdown"]) for row in table)
        sections.append(f"## {bench} protocol on the real test scenes of `3dmatch_real`\n\n"
                        f"Command: `regtr-benchmark 3dmatch --root {real} --benchmark {bench} --scenes test "
                        f"--method {REAL_METHODS} --threads 2` (the methods interleaved pair by pair, so both are "
                        "timed under the same machine conditions). The "
                        "two test scenes (hotel3, mit_lab_hj) are reporting-only: no model was trained, selected or "
                        "calibrated on them ([real 3DMatch](#real-3dmatch--3dlomatch-bundled-regtr-vs-fpfh--ransac-3dmatch_real)).\n" + per_method)
        readme_rows.append((f"{bench} real test scenes (2)", table))

    if real_summaries:
        targets = targets_table(real_summaries)
        sections.insert(len(sections) - len(real_summaries), "## Pair mode against FPFH + RANSAC on the real test "
                        "scenes (issue #24's targets)\n\n" + targets)
    lidar_draws: dict[int, dict[str, dict[str, Any]]] = {}
    keyframes = args.shared / "data" / "lidar_keyframes"
    if (keyframes / f"{LIDAR_SEQUENCE}.npz").is_file():
        commands, per_method = [], ""
        for seed, limit in LIDAR_DRAWS:
            out = work / "lidar" / f"seed{seed}"
            lidar_args = ["--sequence", LIDAR_SEQUENCE, "--min-distance", "10", "--max-distance", "30", "--random-yaw",
                          "--seed", str(seed), "--limit", str(limit), "--method", LIDAR_METHODS, "--threads", "2"]
            run_tool("regtr_core.cli.benchmark", ["lidar", "--data", str(keyframes), *lidar_args, *bench_model,
                                                  "--out", str(out)], env)
            commands.append(f"`regtr-benchmark lidar --data {keyframes} {' '.join(lidar_args)}`")
            table = []
            for method in LIDAR_METHODS.split(","):
                lidar_draws.setdefault(seed, {})[method] = load(out / method / "summary.json")
                table.append({"method": method, "success_rate": lidar_draws[seed][method]["recall"],
                              "time_ms_median": lidar_draws[seed][method]["time_ms_median"],
                              "markdown": (out / method / "summary.md").read_text()})
            per_method += "".join(f"\n#### {row['method']}, seed {seed}\n\n" + strip_title(row["markdown"])
                                  for row in table)
            readme_rows.append((f"LiDAR {LIDAR_SEQUENCE} 10-30 m, any yaw (seed {seed})", table))
        lidar_targets = lidar_targets_table(lidar_draws)
        sections.append(f"## LiDAR pairs 10-30 m apart at any heading (`lidar_keyframes/{LIDAR_SEQUENCE}`, "
                        "issue #25's targets)\n\n"
                        f"Commands: {' and '.join(commands)} (the methods interleaved pair by pair). Real Ouster "
                        "keyframes no model was trained on "
                        "([BASELINES.md](BASELINES.md#lidar-registration-protocol-regtr-benchmark-lidar)).\n\n"
                        + lidar_targets + per_method)
    modelnet = args.shared / "data" / "modelnet_airplane_2048.npz"
    for partial in (0.7, 0.5):
        if not modelnet.is_file():
            break
        out = work / "compare" / f"modelnet_{partial}"
        run_tool("regtr_ros.cli.compare", [str(modelnet), "--dataset", "modelnet", "--partial", str(partial),
                                           "--categories", "all", "--limit", str(args.modelnet_limit),
                                           "--methods", PAIR_METHODS, *bench_model, "--out", str(out)], env)
        name = "ModelNet" if partial == 0.7 else "ModelLoNet"
        sections.append(f"## {name} protocol (partial {partial}) on {args.modelnet_limit} airplane test shapes\n\n"
                        f"Command: `regtr-compare {modelnet} --dataset modelnet --partial {partial} --categories all "
                        f"--limit {args.modelnet_limit} --methods {PAIR_METHODS}`. Airplane is a training category "
                        "of REGTR (modelnet40_half1); the paper evaluates on the other 20 categories.\n\n"
                        + strip_title((out / "comparison.md").read_text()) + "\n"
                        + figure(out / "comparison_cdf.png", f"modelnet_{partial}_compare_cdf", figures) + "\n")
        readme_rows.append((f"{name} airplane ({args.modelnet_limit} shapes)",
                            load(out / "comparison.json")["methods"]))

    header = ("# Evaluation results (generated)\n\nGenerated by `benchmarks/make_results.py` "
              f"on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} in {time.time() - started:.0f} s.\n\n"
              f"Machine: {machine()}.\n\nWeights: {args.checkpoint or 'bundled (profile auto: rgbd.pth for RGB-D fragments, lidar.pth for LiDAR, regtr_core/inference/profiles.py)'}"
              f"{' (config ' + args.config + ')' if args.config else ''}. Baseline parameters: "
              "[BASELINES.md](BASELINES.md). Do not edit by hand: rerun the script.\n\n")
    replace_between(docs / "RESULTS.md", demote(header + "\n".join(sections)), EVAL_BEGIN, EVAL_END)
    replace_between(REPO / "README.md", readme_snippet(readme_rows))
    if real_summaries:
        replace_between(REPO / "README.md", targets, TARGETS_BEGIN, TARGETS_END)
    if lidar_draws:
        replace_between(REPO / "README.md", lidar_targets, LIDAR_TARGETS_BEGIN, LIDAR_TARGETS_END)
    print(f"wrote the evaluation section of {docs / 'RESULTS.md'}, the README table and {figures}/eval_*.png",
          file=sys.stderr)
    return 0


README_BEGIN, README_END = "<!-- results:begin -->", "<!-- results:end -->"
EVAL_BEGIN, EVAL_END = "<!-- eval:begin -->", "<!-- eval:end -->"
TARGETS_BEGIN, TARGETS_END = "<!-- targets:begin -->", "<!-- targets:end -->"
LIDAR_TARGETS_BEGIN, LIDAR_TARGETS_END = "<!-- lidar-targets:begin -->", "<!-- lidar-targets:end -->"
#: issue #24's musts on the two real test scenes: registration recall at least FPFH + RANSAC's and these
TARGET_RECALL = {"3DMatch": 0.85, "3DLoMatch": 0.35}
TARGET_LATENCY_RATIO, TARGET_PRECISION, TARGET_RECALL_AT = 1 / 3, 0.95, 0.85


def targets_table(summaries: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown: per benchmark, the pair mode's (``regtr``) and the network's (``regtr_network``) registration recall
    against FPFH + RANSAC's, median latencies and their ratio, the acceptance rule's precision and recall with the
    accepted poses per method, and whether each of issue #24's musts holds. ``summaries``: benchmark -> method ->
    ``regtr-benchmark`` summary.json."""
    rows, checks = [], []
    for bench, by_method in summaries.items():
        ours, net, fpfh = by_method["regtr"], by_method["regtr_network"], by_method["fpfh_ransac"]
        acc = ours["acceptance"]
        ratio = ours["time_ms_median"] / fpfh["time_ms_median"]
        sources = ", ".join(f"{n} {name}" for name, n in acc["accepted_by_source"].items())
        rows.append(f"| {bench} | **{100 * ours['registration_recall']:.1f} %** | "
                    f"{100 * net['registration_recall']:.1f} % | {100 * fpfh['registration_recall']:.1f} % | {ours['time_ms_median']:.0f} / "
                    f"{fpfh['time_ms_median']:.0f} ms ({ratio:.2f}) | {100 * acc['precision']:.1f} % / "
                    f"{100 * acc['recall']:.1f} % | {sources} |")
        floor = TARGET_RECALL[bench]
        checks += [(f"{bench}: RR ≥ FPFH + RANSAC's and ≥ {100 * floor:.0f} %",
                    ours["registration_recall"] >= max(fpfh["registration_recall"], floor)),
                   (f"{bench}: median latency ≤ 1/3 of FPFH + RANSAC's", ratio <= TARGET_LATENCY_RATIO),
                   (f"{bench}: acceptance precision ≥ {100 * TARGET_PRECISION:.0f} % at recall ≥ "
                    f"{100 * TARGET_RECALL_AT:.0f} %", acc["precision"] >= TARGET_PRECISION
                    and acc["recall"] >= TARGET_RECALL_AT)]
    lines = ["<!-- generated by benchmarks/make_results.py; do not edit -->",
             "| benchmark (2 test scenes) | pair mode RR | network alone RR | FPFH + RANSAC RR | median latency: "
             "pair mode / FPFH + RANSAC (ratio) | acceptance precision / recall | accepted poses by method |",
             "|---|---:|---:|---:|---:|---:|---|", *rows, "",
             "Pair mode = the node's defaults (`Pipeline.register_pair`: the network, the acceptance rule and, for "
             "refused pairs, the network at a finer input scale, the classical fallback and the network with the "
             "source turned); RR = 3DMatch registration recall, mean of the two scenes; "
             "precision = accepted poses that are correct, recall = correct poses that are accepted (all pairs of "
             "both scenes); the three methods interleaved pair by pair in one run, 2 CPU threads.", "", "| must (issue #24) | holds |", "|---|---|",
             *(f"| {text} | {'yes' if ok else '**no**'} |" for text, ok in checks)]
    return "\n".join(lines) + "\n"


#: issue #25's musts on LiDAR pairs 10-30 m apart at a random yaw: RR above FPFH + RANSAC's and at least this, the
#: successes' median errors at most these, the median latency ratio at most this, the acceptance precision at least this
LIDAR_TARGET_RECALL, LIDAR_TARGET_RTE_M, LIDAR_TARGET_RRE_DEG = 0.95, 0.10, 0.3
LIDAR_TARGET_LATENCY_RATIO, LIDAR_TARGET_PRECISION = 1 / 5, 0.98


def lidar_targets_table(draws: dict[int, dict[str, dict[str, Any]]]) -> str:
    """Markdown: per pair draw and for all of them together, pair mode's (``regtr``) registration recall, the median
    RRE / RTE of its successes, its median latency and acceptance precision / recall against FPFH + RANSAC's recall and
    latency, and whether each of issue #25's musts holds: recall and precision over all draws' pairs together, errors
    and latency ratio in every draw. ``draws``: seed of the draw -> method -> ``regtr-benchmark lidar`` summary.json."""

    def errors(summary: dict[str, Any]) -> str:
        return "–" if not summary["successes"] else (f"{summary['rre_deg_median']:.2f}° / "
                                                     f"{100 * summary['rte_m_median']:.1f} cm")

    ours_all, fpfh_all = ([by_method[name] for by_method in draws.values()] for name in ("regtr", "fpfh_ransac"))
    ratios = [ours["time_ms_median"] / fpfh["time_ms_median"] for ours, fpfh in zip(ours_all, fpfh_all)]
    rows = [f"| seed {seed} ({ours['pairs_evaluated']} of {ours['pairs_drawn']} drawn) | {ours['pairs_evaluated']} | "
            f"**{100 * ours['recall']:.1f} %** | {errors(ours)} | {ours['time_ms_median']:.0f} ms | "
            f"{100 * fpfh['recall']:.1f} % | {fpfh['time_ms_median']:.0f} ms ({ratio:.2f}) | "
            f"{100 * ours['acceptance']['precision']:.1f} % / {100 * ours['acceptance']['recall']:.1f} % |"
            for seed, ours, fpfh, ratio in zip(draws, ours_all, fpfh_all, ratios)]
    pairs = sum(ours["pairs_evaluated"] for ours in ours_all)
    successes = sum(ours["successes"] for ours in ours_all)
    accepted = sum(ours["acceptance"]["accepted"] for ours in ours_all)
    accepted_right = sum(sum(ours["acceptance"]["correct_by_source"].values()) for ours in ours_all)
    recall, fpfh_recall = successes / pairs, sum(fpfh["successes"] for fpfh in fpfh_all) / pairs
    precision = accepted_right / accepted if accepted else float("nan")
    accepted_recall = accepted_right / successes if successes else float("nan")
    rows.append(f"| all draws | {pairs} | **{100 * recall:.1f} %** | | | {100 * fpfh_recall:.1f} % | | "
                f"{100 * precision:.1f} % / {100 * accepted_recall:.1f} % |")
    errors_hold = all(ours["successes"] and ours["rte_m_median"] <= LIDAR_TARGET_RTE_M
                      and ours["rre_deg_median"] <= LIDAR_TARGET_RRE_DEG for ours in ours_all)
    latency_holds = all(ratio <= LIDAR_TARGET_LATENCY_RATIO for ratio in ratios)
    checks = [(f"RR ≥ {100 * LIDAR_TARGET_RECALL:.0f} % and above FPFH + RANSAC's (all draws)",
               recall >= LIDAR_TARGET_RECALL and recall > fpfh_recall),
              (f"median RTE ≤ {100 * LIDAR_TARGET_RTE_M:.0f} cm and RRE ≤ {LIDAR_TARGET_RRE_DEG}° of the successes "
               "(each draw)", errors_hold),
              ("median latency ≤ 1/5 of FPFH + RANSAC's (each draw)", latency_holds),
              (f"acceptance precision ≥ {100 * LIDAR_TARGET_PRECISION:.0f} % (all draws)",
               precision >= LIDAR_TARGET_PRECISION)]
    first = ours_all[0]
    lines = ["<!-- generated by benchmarks/make_results.py; do not edit -->",
             "| pair draw | pairs | pair mode RR | median RRE / RTE of its successes | its median latency | "
             "FPFH + RANSAC RR | its median latency (ratio) | acceptance precision / recall |",
             "|---|---:|---:|---:|---:|---:|---:|---:|", *rows, "",
             f"Pairs of `{first['sequence']}` {first['min_distance_m']:g}-{first['max_distance_m']:g} m apart whose "
             "label ICP verified, the source under a uniform random yaw; success RRE < 5° and RTE < 2 m; pair mode = "
             "the node's defaults (`Pipeline.register_pair`: the network at four headings and the search, the "
             "acceptance rule); both methods interleaved pair by pair, 2 CPU threads.", "",
             "| must (issue #25) | holds |", "|---|---|",
             *(f"| {text} | {'yes' if ok else '**no**'} |" for text, ok in checks)]
    return "\n".join(lines) + "\n"


def replace_between(path: Path, snippet: str, begin: str = README_BEGIN, end: str = README_END) -> None:
    """Replace the text of ``path`` between the ``begin`` / ``end`` markers (default: the README's results table)
    with ``snippet``."""
    text = path.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{path}: markers {begin} / {end} not found")
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    path.write_text(f"{head}{begin}\n{snippet.rstrip()}\n{end}{tail}")


def demote(markdown: str) -> str:
    """``markdown`` with every heading one level lower (a generated document becomes a section of RESULTS.md)."""
    return re.sub(r"^(#+) ", r"#\1 ", markdown, flags=re.M)


def readme_snippet(rows: list[tuple[str, list[dict[str, Any]]]]) -> str:
    """README table: success rate % and median time per dataset and method (from comparison.json)."""
    methods = list(dict.fromkeys(r["method"] for _, table in rows for r in table if "note" not in r))

    def cell(table: list[dict], method: str) -> str:
        row = next((r for r in table if r["method"] == method and "note" not in r), None)
        if row is None:
            return "–"
        rate = "–" if row.get("success_rate") is None else f"{100 * row['success_rate']:.0f} %"
        return f"{rate} / {row['time_ms_median']:.0f} ms" if row.get("time_ms_median") is not None else rate

    lines = ["<!-- generated by benchmarks/make_results.py with docs/RESULTS.md's evaluation section; do not edit -->",
             "| input | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    lines += [f"| {name} | " + " | ".join(cell(table, m) for m in methods) + " |" for name, table in rows]
    lines.append("\nCells: success rate / median time per pair or frame (CPU). Success: RRE < 15° and RTE < 0.3 m "
                 "(bags; odometry per frame step), the 3DMatch criterion (3DMatch / 3DLoMatch: registration recall, mean "
                 "of the two scenes), RRE < 5° and RTE < 2 m (LiDAR), RRE < 10° and "
                 "RTE < 0.1 (ModelNet). Details, figures and every other result: [docs/RESULTS.md](docs/RESULTS.md).")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
