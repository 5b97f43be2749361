"""The paper's evaluation protocols on the authors' data layouts (spec §12), as a library: 3DMatch / 3DLoMatch
(:class:`ThreeDMatchLayout` = the authors' ``predator`` layout, :class:`RealLayout` = ``3dmatch_real``;
:func:`locate_3dmatch`, :func:`run_3dmatch`, :func:`run_3dmatch_interleaved`) and ModelNet partial-to-partial
(:func:`run_modelnet`), with their reports (:func:`format_3dmatch`, :func:`format_modelnet`, :func:`write_reports`);
:func:`register_interleaved` for several methods on one pair. The LiDAR protocol is
:mod:`regtr_core.evaluation.lidar_protocol`.
``regtr-benchmark`` (:mod:`regtr_core.cli.benchmark`) documents the layouts, metrics and outputs.
"""
from __future__ import annotations

import collections
import csv
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence

import numpy as np

from regtr_core.evaluation import metrics
from regtr_core.evaluation.baselines import PairMethod, make_pair_method
from regtr_core.errors import PointCloudFileError
from regtr_core.pointcloud_io import load_info_pickle
from regtr_core.inference.profiles import AUTO

BENCHMARKS = ("3DMatch", "3DLoMatch")
LAYOUTS = ("auto", "predator", "3dmatch_real")
SCENE_SETS = ("test", "val", "train", "all")
MODELNET_PARTIALS = (0.7, 0.5)
# spec §12 / the reference's DGR-style success (reported as a secondary number)
DGR_RRE_DEG, DGR_RTE_M = 15.0, 0.3
# ModelNet validation-style success used for the recall column (spec §11)
MODELNET_RRE_DEG, MODELNET_RTE = 10.0, 0.1


class BenchmarkDataError(ValueError):
    """The benchmark data folder does not have the expected layout, or requested items are missing."""


# ------------------------------------------------------------------------------------ reporting
def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]], floatfmt: str = ".3f") -> str:
    """GitHub Markdown table; floats formatted with ``floatfmt``, nan shown as '–'."""
    def cell(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return "–" if not np.isfinite(v) else format(float(v), floatfmt)
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def json_ready(value: Any) -> Any:
    """Recursively convert numpy scalars/arrays and non-finite floats (-> None) for json.dump."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write dict rows (same keys) as CSV; floats with 6 significant digits."""
    if not rows:
        path.write_text("")
        return
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, (float, np.floating)) else v) for k, v in row.items()})


def progress(iterable: Iterable[Any], total: int, desc: str, enabled: bool = True) -> Iterable[Any]:
    """tqdm progress bar on stderr (plain iteration when disabled)."""
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="pair", file=sys.stderr)


# --------------------------------------------------------------------------------------- method
def in_sensor_frames(dataset: str) -> bool:
    """Whether the clouds of benchmark ``dataset`` are each in their sensor's frame: 3DMatch fragments are,
    ModelNet's object-centred shapes are not (``Registrar.register(..., sensor_frames=...)``)."""
    return dataset != "modelnet"


def build_method(name: str, checkpoint: Optional[str] = None, config: Optional[str] = None,
                 device: str = "cpu", voxel_size: Optional[float] = None, profile: str = AUTO,
                 sensor_frames: bool = True) -> PairMethod:
    """A pair method by name; "regtr" (the node's pair mode), "regtr_exhaustive" (the same with its opt-in
    exhaustive last step) and "regtr_network" (the network alone) load
    ``checkpoint`` (None = the bundled weights of ``profile``)
    with ``config`` (preset name / yaml; needed for official-layout checkpoints); ``sensor_frames``: whether the
    clouds are in their sensors' frames (:meth:`regtr_core.Registrar.register`; False for ModelNet)."""
    if name in ("regtr", "regtr_exhaustive", "regtr_network"):
        return make_pair_method(name, checkpoint=checkpoint, config=config, profile=profile, device=device,
                                voxel_size=voxel_size, sensor_frames=sensor_frames)
    return make_pair_method(name, voxel_size=voxel_size)


def register_interleaved(methods: Sequence[PairMethod], k: int, src_xyz: np.ndarray,
                         tgt_xyz: np.ndarray) -> list[tuple[np.ndarray, float, dict[str, Any]]]:
    """Pair number ``k`` (source (N, 3), target (M, 3), each in its own frame) registered by every method in
    turn, starting with method ``k mod len(methods)``, so that over a run each method goes first equally
    often; returns (pose (4, 4) source -> target, ms, outcome) per method, in the order of ``methods``, with
    outcome the method's verdict on its pose (``outcome()``: ``{"status", "pose_source"}``; empty for methods
    that give none)."""
    results: list[tuple[np.ndarray, float, dict[str, Any]]] = [None] * len(methods)  # type: ignore[list-item]
    for j in np.roll(np.arange(len(methods)), -k):
        pose, ms = methods[j].register(src_xyz, tgt_xyz)
        results[j] = (pose, ms, methods[j].outcome() if hasattr(methods[j], "outcome") else {})
    return results


# -------------------------------------------------------------------------------------- 3DMatch
@dataclass(frozen=True)
class FragmentPair:
    """One benchmark pair: ``scene``, fragment indices, fragment paths, GT pose (4, 4) src -> tgt."""
    scene: str
    src_index: int
    tgt_index: int
    src_path: Path
    tgt_path: Path
    pose_gt: np.ndarray


@dataclass(frozen=True)
class ThreeDMatchLayout:
    """Predator layout, resolved: fragment root (holding ``test/<scene>/``), info pkl, folder of per-scene
    gt.log. Pairs = the info pkl's; clouds = ``cloud_bin_K.pth`` files."""
    fragments_root: Path
    info_pkl: Path
    gt_dir: Path
    name = "predator"

    def pairs(self, scenes: Optional[Sequence[str]] = None) -> list[FragmentPair]:
        """Info-pkl pairs (of ``scenes`` when given)."""
        pairs = load_info_pairs(self)
        return [p for p in pairs if p.scene in set(scenes)] if scenes else pairs

    def has_clouds(self, pair: FragmentPair) -> bool:
        """Both fragment files exist."""
        return pair.src_path.is_file() and pair.tgt_path.is_file()

    def clouds(self, pair: FragmentPair) -> tuple[np.ndarray, np.ndarray]:
        """(source (N, 3), target (M, 3)) float32, each in its own fragment frame."""
        from regtr_core.pointcloud_io import load_points

        return load_points(pair.src_path), load_points(pair.tgt_path)


@dataclass(frozen=True)
class RealLayout:
    """``3dmatch_real`` layout: ``root/<scene>.npz`` fragments, ``gt_dir/<scene>/gt.log, gt.info``.
    Pairs = the ``gt.log`` pairs the protocol scores (:func:`regtr_core.evaluation.metrics.protocol_pair_mask`)."""
    root: Path
    gt_dir: Path
    name = "3dmatch_real"
    _scene_cache: dict = field(default_factory=dict, compare=False, repr=False)

    def scene_names(self, scenes: Optional[Sequence[str]] = None) -> list[str]:
        """Scene names, with the sets ``test`` (default), ``val``, ``train``, ``all`` expanded; every scene
        must have a ``gt.log`` under ``gt_dir``."""
        from regtr_core.training.datasets import threedmatch_real as real

        listed = sorted(p.parent.name for p in self.gt_dir.glob("*/gt.log"))
        splits = real.scene_splits(self.root)
        sets = {"all": listed, "test": real.reporting_scenes(self.root), "val": list(real.VAL_SCENES),
                "train": [s for s in listed if splits.get(s) == "train"]}
        names = [n for item in (scenes or ["test"]) for n in sets.get(item, [item])]
        unknown = [n for n in names if n not in listed]
        if unknown:
            raise BenchmarkDataError(f"scenes {unknown} have no gt.log under {self.gt_dir}; available: {listed} "
                                     f"or one of {SCENE_SETS}")
        return list(dict.fromkeys(names))

    def pairs(self, scenes: Optional[Sequence[str]] = None) -> list[FragmentPair]:
        """Scored ``gt.log`` pairs (i, j) of ``scenes``: source = fragment j, target = fragment i."""
        pairs = []
        for scene in self.scene_names(scenes):
            gt = metrics.read_gt_log(self.gt_dir / scene / "gt.log")
            npz = self.root / f"{scene}.npz"
            keep = metrics.protocol_pair_mask(gt)
            pairs += [FragmentPair(scene, int(j), int(i), npz, npz, pose)
                      for (i, j), pose in zip(gt.pairs[keep], gt.matrices[keep])]
        return pairs

    def has_clouds(self, pair: FragmentPair) -> bool:
        """The scene file exists."""
        return pair.src_path.is_file()

    def clouds(self, pair: FragmentPair) -> tuple[np.ndarray, np.ndarray]:
        """(source (N, 3), target (M, 3)) float32 in their own fragment frames; keeps one scene loaded."""
        from regtr_core.training.datasets.threedmatch_real import SceneFragments

        if pair.scene not in self._scene_cache:
            self._scene_cache.clear()
            self._scene_cache[pair.scene] = SceneFragments.load(self.root, pair.scene)
        scene = self._scene_cache[pair.scene]
        try:
            return scene.fragment(pair.src_index), scene.fragment(pair.tgt_index)
        except KeyError as exc:
            raise BenchmarkDataError(f"{pair.src_path}: {exc}") from exc


def _first_existing(candidates: Sequence[Path], what: str) -> Path:
    for path in candidates:
        if path.exists():
            return path
    listing = "\n  ".join(str(p) for p in candidates)
    raise BenchmarkDataError(f"{what} not found; looked at:\n  {listing}")


def is_real_layout(root: Path, benchmark: str) -> bool:
    """``root`` holds the ``3dmatch_real`` layout: ``benchmarks/<benchmark>/<scene>/`` with ``<scene>.npz``."""
    folder = Path(root) / "benchmarks" / benchmark
    return folder.is_dir() and any((Path(root) / f"{d.name}.npz").is_file() for d in folder.iterdir())


def locate_3dmatch(root: Path, benchmark: str, info: Optional[Path] = None, gt_dir: Optional[Path] = None,
                   layout: str = "auto") -> ThreeDMatchLayout | RealLayout:
    """Find the pieces of a ``layout`` (``auto``: ``3dmatch_real`` when :func:`is_real_layout`, else
    ``predator``) under ``root``; explicit ``info`` / ``gt_dir`` win."""
    if benchmark not in BENCHMARKS:
        raise BenchmarkDataError(f"benchmark must be one of {BENCHMARKS}, got {benchmark!r}")
    if layout not in LAYOUTS:
        raise BenchmarkDataError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    root = Path(root)
    if not root.is_dir():
        raise BenchmarkDataError(f"--root {root} is not a folder")
    if layout == "3dmatch_real" or (layout == "auto" and info is None and is_real_layout(root, benchmark)):
        gt = Path(gt_dir) if gt_dir else _first_existing([root / "benchmarks" / benchmark], f"{benchmark} gt.log folder")
        return RealLayout(root, gt)
    pkl_name = f"test_{benchmark}_info.pkl"
    info_pkl = Path(info) if info else _first_existing(
        [root / "3dmatch_info" / pkl_name, root / pkl_name, root / "configs" / "indoor" / f"{benchmark}.pkl",
         root / "src" / "datasets" / "3dmatch" / pkl_name], f"{benchmark} info pkl")
    gt = Path(gt_dir) if gt_dir else _first_existing(
        [root / "3dmatch_benchmarks" / benchmark, root / "benchmarks" / benchmark,
         root / "configs" / "benchmarks" / benchmark, root / "src" / "datasets" / "3dmatch" / "benchmarks" / benchmark],
        f"{benchmark} gt.log folder")
    fragments = _first_existing([root / "indoor", root / "data" / "indoor", root], "fragment folder (test/<scene>/)")
    return ThreeDMatchLayout(fragments, info_pkl, gt)


_BIN = re.compile(r"cloud_bin_(\d+)\.pth$")


def load_info_pairs(layout: ThreeDMatchLayout) -> list[FragmentPair]:
    """Pairs of the info pkl (``src``, ``tgt`` relative paths, ``rot`` (3,3), ``trans`` (3,1) src -> tgt)."""
    try:
        info = load_info_pickle(layout.info_pkl)
    except PointCloudFileError as exc:
        raise BenchmarkDataError(str(exc)) from exc
    pairs = []
    for src, tgt, rot, trans in zip(info["src"], info["tgt"], info["rot"], info["trans"]):
        ms, mt = _BIN.search(str(src)), _BIN.search(str(tgt))
        if ms is None or mt is None:
            raise BenchmarkDataError(f"{layout.info_pkl}: unexpected fragment name {src!r} / {tgt!r}")
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = np.asarray(rot, dtype=np.float64), np.asarray(trans, dtype=np.float64).ravel()
        pairs.append(FragmentPair(Path(str(src)).parent.name, int(ms.group(1)), int(mt.group(1)),
                                  layout.fragments_root / str(src), layout.fragments_root / str(tgt), pose))
    return pairs


def _nanmean(values: Sequence[float]) -> float:
    """Mean of the finite values (nan when there are none)."""
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def _summarise_scenes(scene_results: dict[str, metrics.SceneResult], times: dict[str, list[float]]) -> dict[str, Any]:
    per_scene = {}
    for scene, res in scene_results.items():
        dgr = metrics.registration_recall(res.rre_deg, res.rte, DGR_RRE_DEG, DGR_RTE_M)
        per_scene[scene] = {"pairs": int(len(res.pairs)), "successes": int(res.success.sum()),
                            "recall": res.recall, "rre_deg_median": res.median_rre_deg,
                            "rte_m_median": res.median_rte, "dgr_recall": dgr,
                            "time_ms_median": float(np.median(times[scene])) if times[scene] else float("nan")}
    vals = list(per_scene.values())
    time_median = float(np.median(np.concatenate(list(times.values())))) if any(times.values()) else float("nan")
    return {
        "registration_recall": float(np.mean([v["recall"] for v in vals])),
        "rre_deg": _nanmean([v["rre_deg_median"] for v in vals]),
        "rte_m": _nanmean([v["rte_m_median"] for v in vals]),
        "dgr_recall": float(np.mean([v["dgr_recall"] for v in vals])),
        "time_ms_median": time_median,
        "all_pairs": _pooled(list(scene_results.values()), time_median),
        "per_scene": per_scene,
    }


def _pooled(results: Sequence[metrics.SceneResult], time_ms_median: float) -> dict[str, Any]:
    """Every scene's scored pairs as one set: recall, medians of RRE / RTE over the registered ones."""
    success = np.concatenate([r.success for r in results])
    rre, rte = (np.concatenate([getattr(r, k)[r.success] for r in results]) for k in ("rre_deg", "rte"))
    return {"pairs": int(len(success)), "successes": int(success.sum()),
            "recall": float(success.mean()) if len(success) else float("nan"),
            "rre_deg_median": float(np.median(rre)) if len(rre) else float("nan"),
            "rte_m_median": float(np.median(rte)) if len(rte) else float("nan"),
            "dgr_recall": metrics.registration_recall(np.concatenate([r.rre_deg for r in results]),
                                                      np.concatenate([r.rte for r in results]),
                                                      DGR_RRE_DEG, DGR_RTE_M),
            "time_ms_median": time_ms_median}


def first_per_scene(pairs: Sequence[FragmentPair], n: Optional[int]) -> list[FragmentPair]:
    """The first ``n`` pairs of every scene, order kept (all when ``n`` is None)."""
    if n is None:
        return list(pairs)
    seen: dict[str, int] = {}
    kept = []
    for pair in pairs:
        seen[pair.scene] = seen.get(pair.scene, 0) + 1
        if seen[pair.scene] <= n:
            kept.append(pair)
    return kept


def run_3dmatch(method: PairMethod, layout: ThreeDMatchLayout | RealLayout, out: Path, benchmark: str,
                skip_missing: bool = False, limit: Optional[int] = None, scenes: Optional[Sequence[str]] = None,
                show_progress: bool = True, pairs_per_scene: Optional[int] = None) -> dict[str, Any]:
    """Register the layout's pairs (of ``scenes``; the first ``pairs_per_scene`` of each, the first ``limit``
    in all) with ``method``, write ``<scene>/est.log`` + ``pairs.csv`` under ``out`` and return the summary
    dict (see module docstring)."""
    return run_3dmatch_interleaved([method], layout, [out], benchmark, skip_missing, limit, scenes, show_progress,
                                   pairs_per_scene)[0]


def run_3dmatch_interleaved(methods: Sequence[PairMethod], layout: ThreeDMatchLayout | RealLayout, outs: Sequence[Path],
                            benchmark: str, skip_missing: bool = False, limit: Optional[int] = None,
                            scenes: Optional[Sequence[str]] = None, show_progress: bool = True,
                            pairs_per_scene: Optional[int] = None) -> list[dict[str, Any]]:
    """:func:`run_3dmatch` of several ``methods`` in one pass: each pair's clouds are loaded once and registered by
    every method in turn, the first method rotating from pair to pair, so that all methods are timed under the
    same machine conditions (on a machine whose speed drifts from minute to minute, methods run one after the
    other would each be timed in a different spell). ``outs``: one output folder per method. Returns one summary
    per method."""
    pairs = layout.pairs(scenes)
    missing = [p for p in pairs if not layout.has_clouds(p)]
    if missing and not skip_missing:
        raise BenchmarkDataError(f"{len(missing)} of {len(pairs)} pairs lack fragments (first: {missing[0].src_path}); "
                                 "pass --skip-missing to evaluate the available ones (partial result)")
    absent = {id(p) for p in missing}
    pairs = first_per_scene([p for p in pairs if id(p) not in absent], pairs_per_scene)[:limit]
    subset = limit is not None or pairs_per_scene is not None
    if not pairs:
        raise BenchmarkDataError(f"no pair of the {layout.name} layout under {layout.gt_dir.parent} has its fragments")
    estimates: list[dict[str, list]] = [{} for _ in methods]
    label = " + ".join(m.name for m in methods)
    for k, pair in enumerate(progress(pairs, len(pairs), f"{benchmark} {label}", show_progress)):
        for j, (pose, ms, outcome) in enumerate(register_interleaved(methods, k, *layout.clouds(pair))):
            estimates[j].setdefault(pair.scene, []).append((pair, pose, ms, outcome))
    return [_score_3dmatch(method, est, layout, out, benchmark, len(pairs), len(missing), skip_missing, subset)
            for method, est, out in zip(methods, estimates, outs)]


def _score_3dmatch(method: PairMethod, est: dict[str, list], layout: ThreeDMatchLayout | RealLayout, out: Path,
                   benchmark: str, evaluated: int, missing: int, skip_missing: bool, subset: bool) -> dict[str, Any]:
    """Score one method's ``est`` (scene -> [(pair, pose, ms, outcome)]; outcome: the method's verdict,
    ``{"status", "pose_source"}`` or empty): ``<scene>/est.log`` and ``pairs.csv`` under ``out``, and the summary
    dict (with ``acceptance`` when the method gives verdicts: :func:`acceptance_summary`)."""
    rows = []
    scene_results, times = {}, {}
    for scene, items in sorted(est.items()):
        gt_log, gt_info = layout.gt_dir / scene / "gt.log", layout.gt_dir / scene / "gt.info"
        gt, info = metrics.read_gt_log(gt_log), metrics.read_gt_info(gt_info)
        est_pairs = np.array([[p.tgt_index, p.src_index] for p, *_ in items])
        est_poses = np.stack([pose for _, pose, *_ in items])
        (out / scene).mkdir(parents=True, exist_ok=True)
        metrics.write_est_log(out / scene / "est.log", est_pairs, est_poses, gt.num_fragments)
        res = metrics.evaluate_3dmatch_scene(gt, info, est_pairs, est_poses,
                                             missing="skip" if skip_missing or subset else "fail")
        scene_results[scene], times[scene] = res, [ms for _, _, ms, _ in items]
        lookup = {(int(i), int(j)): k for k, (i, j) in enumerate(res.pairs)}
        for pair, pose, ms, outcome in items:
            k = lookup.get((pair.tgt_index, pair.src_index))
            # errors against gt.log when the pair is evaluated (as the summary), else against the pkl pose
            rre = res.rre_deg[k] if k is not None else metrics.relative_rotation_error(pair.pose_gt, pose)
            rte = res.rte[k] if k is not None else metrics.relative_translation_error(pair.pose_gt, pose)
            rows.append({"scene": scene, "src": pair.src_index, "tgt": pair.tgt_index,
                         "rre_deg": float(rre), "rte_m": float(rte),
                         "evaluated": k is not None,
                         "rmse_proxy_m2": float(res.error[k]) if k is not None else float("nan"),
                         "success": bool(res.success[k]) if k is not None else False, "time_ms": ms,
                         **outcome})
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "pairs.csv", rows)
    verdicts = [row for row in rows if row["evaluated"] and "status" in row]
    return {"benchmark": benchmark, "method": method.name, "layout": layout.name, "pairs_evaluated": evaluated,
            "pairs_missing_fragments": missing, "subset": subset, "partial": bool(missing) or subset,
            "criterion": "x^T Omega x / Omega_00 <= 0.2^2 (gt.info), j - i > 1, first gt.log pair ignored",
            **_summarise_scenes(scene_results, times),
            **({"acceptance": acceptance_summary(verdicts)} if verdicts else {})}


def acceptance_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How a method's verdicts match the ground truth over scored pairs ``rows`` (``success``, ``status``,
    ``pose_source``): ``accepted``, ``precision`` (accepted poses that are correct), ``recall`` (correct poses that are
    accepted; nan without any), ``accepted_by_source`` (accepted poses per ``pose_source``) and
    ``correct_by_source`` (accepted correct poses per ``pose_source``)."""
    accepted = [row for row in rows if row["status"] == "accepted"]
    correct = [row for row in rows if row["success"]]
    hits = [row for row in accepted if row["success"]]

    def by_source(subset: Sequence[dict[str, Any]]) -> dict[str, int]:
        return dict(sorted(collections.Counter(row["pose_source"] for row in subset).items()))

    return {"accepted": len(accepted), "precision": len(hits) / len(accepted) if accepted else float("nan"),
            "recall": len(hits) / len(correct) if correct else float("nan"),
            "accepted_by_source": by_source(accepted), "correct_by_source": by_source(hits)}


def acceptance_line(summary: dict[str, Any]) -> str:
    """The summary.md line of a summary's ``acceptance`` (:func:`acceptance_summary`; "" without one)."""
    if "acceptance" not in summary:
        return ""
    acc = summary["acceptance"]
    sources = ", ".join(f"{n} {name}" for name, n in acc["accepted_by_source"].items()) or "none"
    return (f"\nAcceptance (all pairs): {acc['accepted']} accepted ({sources}), precision "
            f"{100 * acc['precision']:.1f} %, recall {100 * acc['recall']:.1f} % of the correct poses.\n")


def format_3dmatch(summary: dict[str, Any]) -> str:
    """summary.md text for :func:`run_3dmatch`."""
    partial = ""
    if summary["partial"]:
        cut = " and the pairs cut by --limit / --pairs-per-scene" if summary.get("subset") else ""
        partial = (f"\n**Partial**: {summary['pairs_evaluated']} pairs evaluated, {summary['pairs_missing_fragments']} "
                   f"pairs without fragments{cut} left out of numerator and denominator.\n")
    columns = ("pairs", "successes", "recall", "rre_deg_median", "rte_m_median", "dgr_recall", "time_ms_median")

    def row(label: str, v: dict[str, Any]) -> tuple:
        return (label, *(100 * v[k] if "recall" in k else v[k] for k in columns))

    rows = [row(s, v) for s, v in summary["per_scene"].items()]
    rows.append(("**mean**", sum(v["pairs"] for v in summary["per_scene"].values()),
                 sum(v["successes"] for v in summary["per_scene"].values()), 100 * summary["registration_recall"],
                 summary["rre_deg"], summary["rte_m"], 100 * summary["dgr_recall"], summary["time_ms_median"]))
    if "all_pairs" in summary:
        rows.append(row("**all pairs**", summary["all_pairs"]))
    table = markdown_table(["scene", "pairs", "ok", "RR %", "RRE ° (median)", "RTE m (median)",
                            f"RR % (RRE<{DGR_RRE_DEG:g}°, RTE<{DGR_RTE_M:g} m)", "time ms"], rows)
    return (f"# {summary['benchmark']} — {summary['method']}\n\nCriterion: {summary['criterion']}; RR = mean of "
            "scene recalls, RRE/RTE = mean over scenes of medians over successful pairs (all pairs: one pool, "
            f"medians); time = median per pair.\n{partial}\n{table}{acceptance_line(summary)}")


# -------------------------------------------------------------------------------------- ModelNet
def modelnet_categories(spec: str) -> Optional[list[str]]:
    """``half2`` (test categories, default), ``half1``, ``all`` (None) or a comma-separated list."""
    from regtr_core.training.datasets.modelnet import MODELNET40_HALF1

    if spec == "all":
        return None
    if spec == "half1":
        return list(MODELNET40_HALF1)
    if spec == "half2":
        return [c for c in MODELNET40_ALL if c not in MODELNET40_HALF1]
    return [c.strip() for c in spec.split(",") if c.strip()]


MODELNET40_ALL = (
    "airplane bathtub bed bench bookshelf bottle bowl car chair cone cup curtain desk door dresser flower_pot "
    "glass_box guitar keyboard lamp laptop mantel monitor night_stand person piano plant radio range_hood sink "
    "sofa stairs stool table tent toilet tv_stand vase wardrobe xbox").split()


def run_modelnet(method: PairMethod, data: Path, partial: float, out: Path, categories: str = "half2",
                 limit: Optional[int] = None, show_progress: bool = True) -> dict[str, Any]:
    """Evaluate ``method`` on deterministic ModelNet test pairs (see module docstring)."""
    from regtr_core.training.datasets import build_dataset

    if partial not in MODELNET_PARTIALS:
        raise BenchmarkDataError(f"--partial must be one of {MODELNET_PARTIALS}, got {partial}")
    if not Path(data).exists():
        raise BenchmarkDataError(f"--data {data} does not exist")
    try:
        dataset = build_dataset("modelnet", root=data, split="test", categories=modelnet_categories(categories),
                                max_shapes=limit, p_keep=partial)
    except ValueError as exc:
        raise BenchmarkDataError(str(exc)) from exc
    if len(dataset) == 0:
        raise BenchmarkDataError(f"no test shapes of categories {categories!r} in {data} "
                                 "(use --categories all for single-category files)")
    rows, gts, ests = [], [], []
    for index in progress(range(len(dataset)), len(dataset), f"ModelNet p={partial} {method.name}", show_progress):
        item = dataset[index]
        pose, ms = method.register(item["src_xyz"], item["tgt_xyz"])
        err_r, err_t = metrics.isotropic_errors(item["pose"], pose)
        cd = metrics.modified_chamfer(item["src_xyz"], item["tgt_xyz"], item["raw"], item["pose"], pose)
        rows.append({"name": item["name"], "rre_deg": float(err_r), "rte": float(err_t), "chamfer": cd, "time_ms": ms})
        gts.append(item["pose"])
        ests.append(pose)
    dcp = metrics.dcp_errors(np.stack(gts), np.stack(ests))
    for row, *vals in zip(rows, dcp["r_mae"], dcp["t_mae"]):
        row["dcp_r_mae_deg"], row["dcp_t_mae"] = vals
    write_csv(out / "pairs.csv", rows)
    rre, rte = np.array([r["rre_deg"] for r in rows]), np.array([r["rte"] for r in rows])
    return {
        "benchmark": f"ModelNet partial {partial}", "method": method.name, "pairs_evaluated": len(rows),
        "categories": categories, "data": str(data),
        "rre_deg_mean": float(rre.mean()), "rre_deg_rmse": float(np.sqrt(np.mean(rre**2))),
        "rte_mean": float(rte.mean()), "rte_rmse": float(np.sqrt(np.mean(rte**2))),
        "chamfer_mean": float(np.mean([r["chamfer"] for r in rows])),
        "dcp_r_rmse_deg": float(np.sqrt(np.mean(dcp["r_mse"]))), "dcp_r_mae_deg": float(np.mean(dcp["r_mae"])),
        "dcp_t_rmse": float(np.sqrt(np.mean(dcp["t_mse"]))), "dcp_t_mae": float(np.mean(dcp["t_mae"])),
        "recall": metrics.registration_recall(rre, rte, MODELNET_RRE_DEG, MODELNET_RTE),
        "time_ms_median": float(np.median([r["time_ms"] for r in rows])),
    }


def format_modelnet(summary: dict[str, Any]) -> str:
    """summary.md text for :func:`run_modelnet`."""
    s = summary
    table = markdown_table(
        ["pairs", "RRE ° mean", "RRE ° RMSE", "RTE mean", "RTE RMSE", "CD", "DCP r MAE °", "DCP t MAE",
         f"recall (RRE<{MODELNET_RRE_DEG:g}°, RTE<{MODELNET_RTE:g})", "time ms"],
        [(s["pairs_evaluated"], s["rre_deg_mean"], s["rre_deg_rmse"], s["rte_mean"], s["rte_rmse"], s["chamfer_mean"],
          s["dcp_r_mae_deg"], s["dcp_t_mae"], 100 * s["recall"], s["time_ms_median"])], floatfmt=".4g")
    return (f"# {s['benchmark']} — {s['method']}\n\nData: `{s['data']}`, categories: {s['categories']}. Isotropic "
            "errors of T_gt^-1 T_est; CD = modified Chamfer distance (squared, spec §12).\n\n" + table)


# ---------------------------------------------------------------------------------------- CLI
def write_reports(out: Path, summary: dict[str, Any], markdown: str) -> None:
    """Write ``summary.json`` and ``summary.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    (out / "summary.md").write_text(markdown)
