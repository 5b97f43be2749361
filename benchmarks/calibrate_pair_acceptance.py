"""Calibrate the pair-mode acceptance rule on real pairs (docs/ACCEPTANCE.md).

    python benchmarks/calibrate_pair_acceptance.py [--test] [--write] [--rgbd-checkpoint P] [--rgbd-only]
                                                   [--out docs/figures] [--cache runs/accept] [--unseen-rate P]

The rule (docs/ACCEPTANCE.md) is scored with the node's own decision, :func:`regtr_core.inference.acceptance.decide`,
on the rows' evidence as arrays (:func:`accepted_mask`). Every pair goes through
``regtr_core.inference.pipeline.Pipeline.register_pair`` with the node's defaults and nothing rejected, so the evidence is the
node's own (:func:`regtr_core.inference.acceptance.pair_evidence`); RGB-D pairs are also registered the other way round, on the
same subsampled clouds, as the node does.

Choice (:func:`choose_rule`, per model, on its calibration pairs only): every combination of FITNESS_GRID,
RMS_GRID, FREE_SPACE_GRID (1.0 = off), CONDITIONING_GRID (0.0 = off) and the AGREED_* grids (values at most
the base thresholds) and CONFIRMED_RMS_GRID (0.0 = off; RGB-D only, LiDAR: off) is scored by its recall R (correct pairs that are accepted) and precision P (accepted pairs that are correct); the rule with the highest recall
among those with ``P >= --precision`` (0.95) wins (ties: higher precision, then the grid's first, strictest,
values). Precision first: a refused pair costs a user one update, a wrong one is a silent bad transform.

* **RGB-D** (the ``rgbd`` profile, or ``--rgbd-checkpoint``): the scored ``gt.log`` pairs of the 3DMatch and
  3DLoMatch protocols of ``3dmatch_real`` (a pair in both lists once); correct = the 3DMatch criterion
  (RMSE proxy over ``gt.info`` below 0.2 m). Chosen on the five **train** scenes: the held-back validation
  scene and the four the model was trained on. The model registers its training scenes more often than a new
  one, so a rule's recall and false-accept rate (wrong pairs that are accepted) are pooled over the five
  scenes, and its precision is computed at the validation scene's rate of correct poses (a scene the model
  has not seen): ``P = R p / (R p + FAR (1 - p))``; ``--unseen-rate`` gives ``p`` for a model that was
  trained on the validation scene too. With ``--test`` the two **test** scenes are then reported
  with the chosen rule.
* **LiDAR** (the ``lidar`` profile): the pairs ``(k, k + 2)`` of the five real ``lidar_keyframes``
  sequences (reference = the chained verified ICP poses; correct = RRE < 5 deg and RTE < 2 m) choose the
  lidar model's rule the same way; ``bags/synthetic_pairs`` is the check (its wrong pair 4 refused).

``--write`` stores each profile's thresholds in its bundled checkpoint (metadata ``acceptance``), which is
where the node's default (``-1`` = the model's value) takes them from; with ``--rgbd-checkpoint`` the rgbd rule goes
into that checkpoint instead (a candidate model, judged with its own rule). ``--rgbd-only`` skips the LiDAR pairs.

Per-pair evidence is cached as CSV under ``--cache`` (delete it after changing a model or the pipeline).
Prints the tables of docs/ACCEPTANCE.md and writes ``pair_acceptance.png`` (free-space violation histograms)
to ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from regtr_core.evaluation import metrics# noqa: E402
from regtr_core.inference.acceptance import (RULE_KEYS, RULE_OFF, Evidence, Thresholds, decide,  # noqa: E402
                                             pair_evidence, reverse_agreement)
from regtr_core.evaluation.protocols import RealLayout  # noqa: E402
from regtr_core.training.datasets.threedmatch_real import TRAIN_SCENES, VAL_SCENES  # noqa: E402
from regtr_core.inference.profiles import PROFILES  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.records import Cloud  # noqa: E402

BENCHMARKS = ("3DMatch", "3DLoMatch")
LIDAR_RRE_DEG, LIDAR_RTE_M = 5.0, 2.0
FITNESS_GRID = (0.3, 0.25, 0.2)
RMS_GRID = (0.5, 0.52, 0.55, 0.6, 1.0)
FREE_SPACE_GRID = (*np.round(np.arange(0.02, 0.201, 0.01), 2), 1.0)
CONDITIONING_GRID = (0.15, 0.12, 0.1, 0.08, 0.06, 0.05, 0.04, 0.03, 0.02, 0.0)
#: relaxed thresholds for poses the polish's seeds converged to (only values at most the base ones are tried)
AGREED_FITNESS_GRID = (0.3, 0.25, 0.2, 0.15, 0.1)
AGREED_CONDITIONING_GRID = CONDITIONING_GRID
#: RMS within which a pose the reverse registration confirms needs no fitness or conditioning test; 0.0 (off) first,
#: so that ties keep it off
CONFIRMED_RMS_GRID = (0.0, 0.44, 0.46, 0.48, 0.5, 0.52)


def rgbd_pairs(root: Path, scenes: Sequence[str]) -> Iterable[tuple[dict, np.ndarray, np.ndarray, Callable]]:
    """(row, source, target, correctness test of a pose) of every scored pair of ``scenes``, each once."""
    seen: set = set()
    for bench in BENCHMARKS:
        layout = RealLayout(root, root / "benchmarks" / bench)
        infos: dict = {}
        for pair in layout.pairs(scenes):
            key = (pair.scene, pair.tgt_index, pair.src_index)
            if key in seen:
                continue
            seen.add(key)
            if pair.scene not in infos:
                info = metrics.read_gt_info(layout.gt_dir / pair.scene / "gt.info")
                infos[pair.scene] = {(int(i), int(j)): m for (i, j), m in zip(info.pairs, info.matrices)}
            info = infos[pair.scene][(pair.tgt_index, pair.src_index)]

            def correct(pose: np.ndarray, gt=pair.pose_gt, info=info) -> bool:
                delta = metrics.invert_poses(gt) @ pose
                return bool(metrics.transformation_error_3dmatch(delta, info) <= metrics.THREEDMATCH_RMSE_THRESHOLD_M ** 2)

            src, tgt = layout.clouds(pair)
            yield ({"set": pair.scene, "benchmark": bench, "pair": f"{pair.src_index}->{pair.tgt_index}"},
                   src, tgt, correct)


def _lidar_correct(gt: np.ndarray) -> Callable[[np.ndarray], bool]:
    def correct(pose: np.ndarray) -> bool:
        return bool(metrics.relative_rotation_error(gt, pose) < LIDAR_RRE_DEG
                    and metrics.relative_translation_error(gt, pose) < LIDAR_RTE_M)
    return correct


def lidar_pairs(shared: Path) -> Iterable[tuple[dict, np.ndarray, np.ndarray, Callable]]:
    """Keyframe pairs (k, k + 2) with both steps verified (source = k + 2, target = k), then the
    synthetic pair bag."""
    from msg_tools.real_sweeps import keyframe_sequences, lidar_keyframes
    from regtr_core.training.datasets import build_dataset

    for name in keyframe_sequences(shared):
        scans, verified, poses = lidar_keyframes(shared, name)
        for k in range(0, len(scans) - 2, 4):
            if verified[k] and verified[k + 1]:
                gt = poses[k] @ poses[k + 1]
                yield {"set": name, "benchmark": "keyframes", "pair": f"{k + 2}->{k}"}, scans[k + 2], scans[k], \
                    _lidar_correct(gt)
    bag = build_dataset("bag", path=str(REPO / "bags" / "synthetic_pairs"), src_topic="/source/points",
                        tgt_topic="/target/points", gt_topic="/ground_truth")
    for k in range(len(bag)):
        sample = bag[k]
        yield {"set": "synthetic_pairs", "benchmark": "bag", "pair": str(k)}, sample["src_xyz"], sample["tgt_xyz"], \
            _lidar_correct(sample["pose"])


def write_acceptance(path: Path, values: dict[str, float]) -> Path:
    """Set ``values`` in ``metadata["acceptance"]`` of the our-format checkpoint at ``path`` (weights and the
    thresholds ``values`` does not name unchanged: ``min_rival_margin`` is chosen elsewhere, docs/ACCEPTANCE.md)."""
    import torch

    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    metadata = ckpt.setdefault("metadata", {})
    metadata["acceptance"] = {**metadata.get("acceptance", {}), **values}
    torch.save(ckpt, path)
    return path


def stored_acceptance(path: Path) -> dict[str, float]:
    """The acceptance thresholds stored in the our-format checkpoint at ``path`` (``metadata["acceptance"]``; {} when
    it stores none)."""
    import torch

    return dict((torch.load(path, map_location="cpu", weights_only=True).get("metadata") or {}).get("acceptance")
                or {})


def evidence_rows(pipeline: Pipeline, pairs: Iterable[tuple[dict, np.ndarray, np.ndarray, Callable]],
                  desc: str, reverse: Optional[Pipeline] = None) -> list[dict[str, Any]]:
    """Register every pair through ``pipeline``; row = identity + correct + evidence, and with ``reverse`` (a
    second pipeline on the same registrar) whether the registration of the same subsampled clouds the other way
    round confirms the pose (``reverse_agrees``). The pipelines are reset first, so a set's rows (its seeded
    subsampling) do not depend on what they registered before."""
    pipeline.reset()
    rows = []
    for row, src, tgt, correct in tqdm(list(pairs), desc=desc, dynamic_ncols=True):
        try:  # subsampled as register_pair would, so that the reverse registration sees the same points
            src, tgt = pipeline.prepare(Cloud(src, 0, "src")), pipeline.prepare(Cloud(tgt, 0, "tgt"))
        except ValueError:
            pass  # register_pair reports the cloud invalid
        record = pipeline.register_pair(Cloud(src, 0, "src"), Cloud(tgt, 0, "tgt"))
        if record.pose is None:
            rows.append({**row, "correct": False, "fitness": 0.0, "inlier_rms_ratio": 1.0, "free_space_violation": 1.0,
                         "translation_conditioning": 0.0, "seeds_agree": 0.0, "reverse_agrees": 0.0})
            continue
        agrees = False
        if reverse is not None:
            back = reverse.register_pair(Cloud(tgt, 0, "src"), Cloud(src, 0, "tgt"))
            agrees = back.pose is not None and reverse_agreement(record.pose, back.pose, record.result.polish_gate)[0]
        rows.append({**row, "correct": correct(record.pose), **pair_evidence(record.result, record.detail),
                     "reverse_agrees": float(agrees)})
    return rows


def cached(path: Path, make: Callable[[], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Rows from the CSV at ``path``, computing and writing it first when absent."""
    if not path.is_file():
        rows = make()
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
            writer.writeheader()
            writer.writerows(rows)
    with path.open() as f:
        return [{**r, "correct": r["correct"] == "True", "fitness": float(r["fitness"] or 0.0),
                 "inlier_rms_ratio": float(r.get("inlier_rms_ratio") or 1.0),
                 "free_space_violation": float(r.get("free_space_violation") or 1.0),
                 "translation_conditioning": float(r.get("translation_conditioning") or 0.0),
                 "seeds_agree": float(r.get("seeds_agree") or 0.0),
                 "reverse_agrees": float(r.get("reverse_agrees") or 0.0)}
                for r in csv.DictReader(f)]


Rule = dict  # RULE_KEYS -> threshold


EVIDENCE = ("fitness", "inlier_rms_ratio", "free_space_violation", "translation_conditioning", "seeds_agree",
            "reverse_agrees")


def columns(rows: Sequence[dict]) -> dict[str, np.ndarray]:
    """The rule's evidence and ``correct`` of ``rows`` as arrays (computed once per set)."""
    cols = {key: np.array([r[key] for r in rows], dtype=np.float64) for key in EVIDENCE}
    cols["correct"] = np.array([r["correct"] for r in rows], dtype=bool)
    return cols


def accepted_mask(cols: dict[str, np.ndarray], rule: Rule) -> np.ndarray:
    """(N,) bool: the rows the node's pair-mode decision accepts with ``rule`` (:func:`regtr_core.inference.acceptance.decide`
    on the rows' evidence as arrays)."""
    evidence = Evidence(cols["fitness"], cols["inlier_rms_ratio"], cols["free_space_violation"],
                        cols["translation_conditioning"], cols["seeds_agree"] > 0.5)
    return decide(evidence, Thresholds(**rule), cols["reverse_agrees"] > 0.5)


def rates(rows: Sequence[dict] | dict[str, np.ndarray], rule: Rule,
          base_rate: Optional[float] = None) -> dict[str, float]:
    """Counts, precision and recall of ``rule`` over ``rows`` (or their :func:`columns`); with ``base_rate``
    the precision is that of a set whose fraction of correct poses is ``base_rate`` (from this set's recall
    and false-accept rate)."""
    cols = rows if isinstance(rows, dict) else columns(rows)
    correct = cols["correct"]
    accepted = accepted_mask(cols, rule)
    tp, fp = int((correct & accepted).sum()), int((accepted & ~correct).sum())
    recall = tp / correct.sum() if correct.any() else float("nan")
    if base_rate is None:
        precision = tp / accepted.sum() if accepted.any() else float("nan")
    else:
        false_accept = fp / (~correct).sum() if (~correct).any() else 0.0
        hits, misses = recall * base_rate, false_accept * (1.0 - base_rate)
        precision = hits / (hits + misses) if hits + misses > 0 else float("nan")
    return {"pairs": len(correct), "correct": int(correct.sum()), "accepted": int(accepted.sum()), "tp": tp,
            "wrong_accepted": fp, "precision": precision, "recall": recall}


def choose_rule(rows: Sequence[dict], precision: float, base_rate: Optional[float] = None,
                confirmed_grid: Sequence[float] = (0.0,)) -> Rule:
    """The rule of the module docstring's choice over ``rows`` (precision at ``base_rate``, see :func:`rates`),
    ``confirmed_max_inlier_rms`` taking the values of ``confirmed_grid``."""
    cols = columns(rows)
    best: tuple = ()
    grids = (FITNESS_GRID, RMS_GRID, FREE_SPACE_GRID, CONDITIONING_GRID, AGREED_FITNESS_GRID, AGREED_CONDITIONING_GRID,
             confirmed_grid)
    for order, values in enumerate(itertools.product(*grids)):
        rule = dict(zip(RULE_KEYS, map(float, values)))
        if (rule["agreed_min_fitness"] > rule["min_fitness"]
                or rule["agreed_min_translation_conditioning"] > rule["min_translation_conditioning"]
                or rule["confirmed_max_inlier_rms"] > rule["max_inlier_rms"]):
            continue
        r = rates(cols, rule, base_rate)
        if not (np.isfinite(r["precision"]) and r["precision"] >= precision):
            continue
        key = (r["recall"], r["precision"], -order)
        if not best or key > best[0]:
            best = (key, rule)
    if not best:
        raise SystemExit("no rule on the grid reaches the precision on the calibration pairs")
    return best[1]


def describe(rule: Rule) -> str:
    return ", ".join(f"{key} {rule[key]:.2f}" for key in RULE_KEYS if key in rule)


def _pct(value: float) -> str:
    return "–" if not np.isfinite(value) else f"{100 * value:.1f}"


def table(groups: dict[str, Sequence[dict]], rule: Rule) -> str:
    lines = [f"| pairs ({describe(rule)}) | scored | correct poses | accepted | accepted wrong | precision % | "
             "recall % |", "|---|---|---|---|---|---|---|"]
    for label, rows in groups.items():
        r = rates(rows, rule)
        lines.append(f"| {label} | {r['pairs']} | {r['correct']} | {r['accepted']} | {r['wrong_accepted']} | "
                     f"{_pct(r['precision'])} | {_pct(r['recall'])} |")
    return "\n".join(lines)


def sweep(calibration: Sequence[dict], base_rate: float, test: Sequence[dict], lidar: Sequence[dict],
          rule: Rule) -> str:
    """The rgbd rule with other ``max_free_space_violation`` values: calibration estimate (five train scenes,
    precision at ``base_rate``), test scenes, wrong LiDAR keyframe pairs accepted."""
    lines = ["| max_free_space_violation | train scenes: precision % | train scenes: recall % | test precision % | "
             "test recall % | LiDAR keyframes: wrong accepted |", "|---|---|---|---|---|---|"]
    for t in (0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.10, 0.12, 0.15, 1.0):
        varied = {**rule, "max_free_space_violation": t}
        c, s, li = rates(calibration, varied, base_rate), rates(test, varied), rates(lidar, varied)
        lines.append(f"| {t:.2f} | {_pct(c['precision'])} | {_pct(c['recall'])} | {_pct(s['precision'])} | "
                     f"{_pct(s['recall'])} | {li['wrong_accepted']} / {li['pairs'] - li['correct']} |")
    return "\n".join(lines)


def agreement_table(groups: dict[str, Sequence[dict]], rule: Rule) -> str:
    """Per set: how often the polish's seeds agree on correct and on wrong poses, and how many of the wrong poses
    they agree on the (never relaxed) free-space test of ``rule`` refuses; the same for the reverse registration."""
    lines = ["| pairs | seeds agree: correct poses % | seeds agree: wrong poses % | wrong poses agreed on, refused by "
             "free space | reverse agrees: correct poses % | reverse agrees: wrong poses % | wrong poses the reverse "
             "agrees on, refused by free space |", "|---|---|---|---|---|---|---|"]
    for label, rows in groups.items():
        cols = columns(rows)
        correct = cols["correct"]
        refused = cols["free_space_violation"] > rule["max_free_space_violation"]
        cells = []
        for agree in (cols["seeds_agree"] > 0.5, cols["reverse_agrees"] > 0.5):
            cells += [_pct(agree[correct].mean() if correct.any() else np.nan),
                      _pct(agree[~correct].mean() if (~correct).any() else np.nan),
                      f"{int((refused & agree & ~correct).sum())} / {int((agree & ~correct).sum())}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def evidence_ranges(rows: Sequence[dict], keys: Sequence[str]) -> str:
    """5-95 % ranges of evidence ``keys`` for the correct and the wrong poses of ``rows``."""
    lines = ["| evidence | correct poses, 5-95 % | wrong poses, 5-95 % |", "|---|---|---|"]
    for key in keys:
        for_ok = [float(r[key]) for r in rows if r["correct"] and r.get(key) not in (None, "")]
        for_bad = [float(r[key]) for r in rows if not r["correct"] and r.get(key) not in (None, "")]
        cells = [("–" if not v else "%.3f – %.3f" % tuple(np.nanpercentile(v, [5, 95]))) for v in (for_ok, for_bad)]
        lines.append(f"| {key} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def plot(path: Path, groups: dict[str, Sequence[dict]], chosen: dict[str, Rule]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {k: v for k, v in groups.items() if v}
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.4))
    bins = np.linspace(0, 0.6, 61)
    for ax, (label, rows) in zip(np.atleast_1d(axes), groups.items()):
        rule = chosen["lidar" if label.startswith("LiDAR") else "rgbd"]
        free = np.array([r["free_space_violation"] if r["fitness"] >= rule["min_fitness"] else np.nan for r in rows])
        ok = np.array([r["correct"] for r in rows], dtype=bool)
        ax.hist(free[~ok], bins=bins, alpha=0.6, color="tab:red", label=f"wrong ({(~ok).sum()})")
        ax.hist(free[ok], bins=bins, alpha=0.6, color="tab:green", label=f"correct ({ok.sum()})")
        if rule["max_free_space_violation"] < 1.0:
            ax.axvline(rule["max_free_space_violation"], color="k", ls="--", lw=1)
        ax.set_title(f"{label} (fitness >= {rule['min_fitness']:.2f})", fontsize=9)
        ax.set_xlabel("free-space violation")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", default=str(REPO.parent / "shared"))
    parser.add_argument("--rgbd-checkpoint", default=None, help="our-format checkpoint instead of the rgbd profile")
    parser.add_argument("--rgbd-only", action="store_true", help="calibrate the rgbd rule only (no LiDAR pairs)")
    parser.add_argument("--precision", type=float, default=0.95, help="precision the chosen rule must keep")
    parser.add_argument("--test", action="store_true", help="also report the test scenes (never used to choose)")
    parser.add_argument("--write", action="store_true",
                        help="store the chosen thresholds in the bundled checkpoints' metadata (acceptance)")
    parser.add_argument("--unseen-rate", type=float, default=None,
                        help="rate of correct poses on a scene the model never saw, for the precision estimate "
                             "(default: the validation scene's; give it for a model trained on that scene too)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--cache", default=str(REPO / "runs" / "accept"))
    parser.add_argument("--out", default=str(REPO / "docs" / "figures"))
    args = parser.parse_args(argv)
    if args.unseen_rate is not None and not 0.0 < args.unseen_rate < 1.0:
        parser.error(f"--unseen-rate must lie strictly between 0 and 1, got {args.unseen_rate}")
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(args.threads)
    shared, cache = Path(args.shared), Path(args.cache)
    root = shared / "data" / "3dmatch_real"
    config = PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, **RULE_OFF)
    loaders = {
        "rgbd": lambda: (Registrar.from_checkpoint(args.rgbd_checkpoint) if args.rgbd_checkpoint
                         else Registrar.default(profile="rgbd")),
        "lidar": lambda: Registrar.default(profile="lidar"),
    }
    pipelines: dict[str, Pipeline] = {}

    def pipeline(profile: str) -> Pipeline:
        if profile not in pipelines:
            pipelines[profile] = Pipeline(loaders[profile](), config)
        return pipelines[profile]

    def rgbd_rows(scenes: Sequence[str], desc: str) -> list[dict[str, Any]]:
        return evidence_rows(pipeline("rgbd"), rgbd_pairs(root, scenes), desc, Pipeline(pipeline("rgbd").registrar,
                                                                                         config))

    val = cached(cache / "rgbd_val.csv", lambda: rgbd_rows(["val"], "val"))
    trained_on = [s for s in TRAIN_SCENES if s not in VAL_SCENES]
    train = cached(cache / "rgbd_train.csv", lambda: rgbd_rows(trained_on, "train"))
    lidar = [] if args.rgbd_only else cached(cache / "lidar.csv",
                                             lambda: evidence_rows(pipeline("lidar"), lidar_pairs(shared), "lidar"))
    test = cached(cache / "rgbd_test.csv", lambda: rgbd_rows(["test"], "test")) if args.test else []
    by = (lambda rows, key, value: [r for r in rows if r[key] == value])
    keyframes, bag = by(lidar, "benchmark", "keyframes"), by(lidar, "benchmark", "bag")
    unseen_rate = (float(np.mean([r["correct"] for r in val])) if args.unseen_rate is None
                   else float(args.unseen_rate))
    chosen = {"rgbd": choose_rule(val + train, args.precision, unseen_rate, CONFIRMED_RMS_GRID)}
    print(f"rgbd: {describe(chosen['rgbd'])} (chosen on the five train scenes, precision >= {args.precision} at "
          f"an unseen scene's rate of correct poses {unseen_rate:.3f})")
    if keyframes:
        chosen["lidar"] = choose_rule(keyframes, args.precision)
        print(f"lidar: {describe(chosen['lidar'])} (chosen on the LiDAR keyframe pairs, precision >= {args.precision})")
    estimate = rates(val + train, chosen["rgbd"], unseen_rate)
    print(f"rgbd rule on the five train scenes: recall {_pct(estimate['recall'])} %, precision at that rate "
          f"{_pct(estimate['precision'])} %")
    if args.rgbd_checkpoint:  # how the bundled model's rule would judge this model's poses
        stored = stored_acceptance(PROFILES["rgbd"])
        bundled_rule = {key: stored[key] for key in chosen["rgbd"]}
        same = rates(val + train, bundled_rule, unseen_rate)
        print(f"the bundled model's rgbd rule ({describe(bundled_rule)}) on these pairs: recall {_pct(same['recall'])} "
              f"%, precision at that rate {_pct(same['precision'])} %, wrong poses accepted on the four training "
              f"scenes {rates(train, bundled_rule)['wrong_accepted']}")
    rgbd = {"RGB-D validation (hotel1), all": val, "RGB-D four training scenes, all": train}
    if test:
        rgbd |= {"RGB-D test scenes, all": test, "RGB-D test, 3DMatch": by(test, "benchmark", "3DMatch"),
                 "RGB-D test, 3DLoMatch": by(test, "benchmark", "3DLoMatch")}
    print()
    print(table(rgbd, chosen["rgbd"]))
    print()
    if keyframes:
        print(table({"LiDAR keyframes (k, k+2)": keyframes, "LiDAR bags/synthetic_pairs": bag}, chosen["lidar"]))
        print()
    print(sweep(val + train, unseen_rate, test, keyframes, chosen["rgbd"]))
    print()
    print(agreement_table(rgbd, chosen["rgbd"]))
    print()
    print("Validation scene, evidence of correct and wrong poses:\n")
    print(evidence_ranges(val, ("free_space_violation", "translation_conditioning", "inlier_rms_ratio", "fitness",
                                "score", "agreement", "certainty")))
    if keyframes:
        print("\nLiDAR keyframe pairs, evidence of correct and wrong poses:\n")
        print(evidence_ranges(keyframes, ("free_space_violation", "translation_conditioning", "inlier_rms_ratio",
                                          "fitness")))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot(out / "pair_acceptance.png", {"RGB-D validation": val, "RGB-D test": test, "LiDAR keyframes": keyframes},
         chosen)
    print(f"\nwrote {out / 'pair_acceptance.png'}")
    if args.write:
        for profile, rule in chosen.items():
            candidate = profile == "rgbd" and args.rgbd_checkpoint
            path = write_acceptance(Path(args.rgbd_checkpoint) if candidate else PROFILES[profile], rule)
            print(f"wrote acceptance {{{describe(rule)}}} into {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
