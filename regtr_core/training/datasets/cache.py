"""Pre-computed pair caches (.npz) and the ``cached_pairs`` dataset that augments them on the fly.

Generating pairs (ray casting, crops) once and training from a cache keeps the training loop's
CPU time for the network. :func:`build_cache` draws ``n_pairs`` samples from any registered dataset,
optionally normalises each pair to the bundled model's training scale (the same
``regtr_core.inference.scale.estimate_scale`` rule the ``Registrar`` applies at inference), voxel-downsamples
both clouds and recomputes GT overlap at that scale.

Cache arrays: ``src_points`` (ΣN, 3) f32, ``src_offsets`` (K+1,) i64, ``tgt_points``, ``tgt_offsets``,
``src_overlap`` (ΣN,) bool, ``tgt_overlap``, ``poses`` (K, 4, 4) f64 src->tgt, ``scales`` (K,) f64
(factor applied to the source data), ``names`` (K,) str.

Command line: ``python -m regtr_core.training.datasets.cache RUN.yaml`` builds every cache named by the
run file's ``data.*`` sections that carry a ``source`` mapping and whose file does not exist yet.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch
import yaml

from regtr_core.training.datasets import build_dataset, register_dataset
from regtr_core.training.datasets.transforms import Sample, apply_pose, paper_augment, rescale, with_overlap
from regtr_core.training.datasets.sensor_shift import SensorShift, sensor_shift
from regtr_core.inference.preprocess import grid_subsample

__all__ = ["CachedPairs", "build_cache", "normalise_pair", "main"]


def normalise_pair(sample: Sample, *, scaling: Optional[Mapping[str, Any]], voxel: Optional[float],
                   overlap_radius: float) -> Sample:
    """Scale a pair to training units, voxel-downsample it and recompute its GT overlap.

    ``scaling``: ``{"coarse_voxel": c, "target_coarse_points": k}`` -> s = estimate_scale(src, tgt, c, k)
    (None: s = 1). ``voxel``: grid size in training units (None: no downsampling). The pose
    translation is scaled by s. Returns the new sample with ``scale`` = s.
    """
    scale = 1.0
    if scaling is not None:
        from regtr_core.inference.scale import estimate_scale

        scale = float(estimate_scale(sample["src_xyz"], sample["tgt_xyz"], scaling["coarse_voxel"],
                                     scaling["target_coarse_points"]))
    pose = np.array(sample["pose"], dtype=np.float64)
    pose[:3, 3] *= scale
    out = {**sample, "pose": pose, "scale": scale}
    for key in ("src_xyz", "tgt_xyz"):
        xyz = np.asarray(sample[key], dtype=np.float32) * np.float32(scale)
        out[key] = grid_subsample(xyz, voxel).numpy() if voxel else xyz
    return with_overlap(out, overlap_radius)


_WORKER: dict[str, Any] = {}


def _init_worker(source: Mapping[str, Any], options: Mapping[str, Any]) -> None:
    """Pool initializer: build the source dataset once per process."""
    torch.set_num_threads(1)
    kwargs = {k: v for k, v in source.items() if k != "name"}
    _WORKER["dataset"] = build_dataset(source["name"], **kwargs)
    _WORKER["options"] = dict(options)


def _draw(index: int) -> Optional[Sample]:
    """Normalised item ``index`` of the worker's source dataset; None where the source refused the item."""
    sample = _WORKER["dataset"][index]
    return None if sample is None else normalise_pair(sample, **_WORKER["options"])


def build_cache(source: Mapping[str, Any], path: str | Path, n_pairs: int, *,
                scaling: Optional[Mapping[str, Any]] = None, voxel: Optional[float] = None,
                overlap_radius: float = 0.0375, min_overlap_points: int = 0, workers: int = 1,
                progress: bool = True) -> Path:
    """Draw ``n_pairs`` from dataset ``source`` (``{name: ..., **kwargs}``), normalise and save to ``path``.

    Items are drawn in index order (``workers`` processes generate them in parallel); items the source
    returns as None (a label that failed its check) and pairs whose src or tgt has fewer than
    ``min_overlap_points`` overlapping points after normalisation are skipped.
    Raises ``ValueError`` if the source runs out first.
    """
    import multiprocessing as mp

    options = {"scaling": scaling, "voxel": voxel, "overlap_radius": overlap_radius}
    _init_worker(source, options)
    n_source = len(_WORKER["dataset"])
    samples: list[Sample] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_pairs, desc=f"cache {Path(path).name}", dynamic_ncols=True)
    pool = mp.get_context("spawn").Pool(workers, _init_worker, (source, options)) if workers > 1 else None
    try:
        stream = pool.imap(_draw, range(n_source), chunksize=2) if pool is not None else map(_draw, range(n_source))
        for sample in stream:
            if sample is None or min(sample["src_overlap"].sum(), sample["tgt_overlap"].sum()) < min_overlap_points:
                continue
            samples.append(sample)
            if bar is not None:
                bar.update(1)
            if len(samples) == n_pairs:
                break
    finally:
        if pool is not None:
            pool.terminate()
        if bar is not None:
            bar.close()
    if len(samples) < n_pairs:
        raise ValueError(f"source dataset {source['name']!r} has only {n_source} items; "
                         f"{len(samples)} usable pairs of the {n_pairs} requested")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    for side in ("src", "tgt"):
        clouds = [s[f"{side}_xyz"] for s in samples]
        arrays[f"{side}_points"] = np.concatenate(clouds).astype(np.float32)
        arrays[f"{side}_offsets"] = np.concatenate([[0], np.cumsum([len(c) for c in clouds])]).astype(np.int64)
        arrays[f"{side}_overlap"] = np.concatenate([s[f"{side}_overlap"] for s in samples]).astype(bool)
    arrays["poses"] = np.stack([s["pose"] for s in samples]).astype(np.float64)
    arrays["scales"] = np.array([s["scale"] for s in samples], dtype=np.float64)
    arrays["names"] = np.array([str(s.get("name", i)) for i, s in enumerate(samples)])
    np.savez(path, **arrays)
    return path


def _load_caches(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """The arrays of one or more :func:`build_cache` files, concatenated as one cache (pairs in file order)."""
    parts = []
    for path in map(Path, paths):
        if not path.is_file():
            raise ValueError(f"pair cache {path} does not exist; build it with "
                             f"'python -m regtr_core.training.datasets.cache RUN.yaml'")
        with np.load(path, allow_pickle=False) as z:
            parts.append({k: z[k] for k in z.files})
    if not parts:
        raise ValueError("cached_pairs needs at least one cache path")
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if not k.endswith("_offsets")}
    for side in ("src", "tgt"):
        starts = np.cumsum([0] + [p[f"{side}_offsets"][-1] for p in parts[:-1]])
        out[f"{side}_offsets"] = np.concatenate([[0]] + [p[f"{side}_offsets"][1:] + s for p, s in zip(parts, starts)])
    return out


@register_dataset("cached_pairs")
class CachedPairs(torch.utils.data.Dataset):
    """Pairs from a :func:`build_cache` file, augmented per ``(seed, epoch, index)`` when ``augment``.

    ``augment``: None (validation/test: pairs as stored) or keyword arguments of
    :func:`regtr_core.training.datasets.transforms.paper_augment` (``rot_sigma``, ``trans_sigma``, ``noise``,
    ``max_points``, ``yaw_only``), plus optional ``yaw_range_deg``: an extra rotation of the source about
    the up axis, uniform in ±yaw_range_deg (consecutive scans of a ground robot differ mostly in yaw), and
    ``scale_range``: both clouds scaled by a factor log-uniform in [1 / scale_range, scale_range] (the
    automatic input scale of inference sets the coarse-point count only approximately), and ``sensor``: the
    mapping of :class:`regtr_core.training.datasets.sensor_shift.SensorShift`, each cloud degraded as another
    depth sensor or view would see it, applied first (in the clouds' sensor frames).
    ``path`` may list several caches, used as one (pairs in file order). ``max_pairs`` keeps only the first pairs.
    """

    def __init__(self, path: str | Path | Sequence[str | Path], augment: Optional[Mapping[str, Any]] = None,
                 seed: int = 0, max_pairs: Optional[int] = None, **_source: Any) -> None:
        self._data = _load_caches([path] if isinstance(path, (str, Path)) else list(path))
        n = self._data["poses"].shape[0]
        self.n = n if max_pairs is None else min(n, int(max_pairs))
        self.augment = dict(augment) if augment is not None else None
        scale_range = (self.augment or {}).get("scale_range", 1.0)
        if not (isinstance(scale_range, (int, float)) and np.isfinite(scale_range) and scale_range >= 1.0):
            raise ValueError(f"augment.scale_range must be a number >= 1 (1 = no scaling), got {scale_range!r}")
        sensor = (self.augment or {}).pop("sensor", None)
        self.sensor = SensorShift.from_mapping(sensor) if sensor is not None else None
        self.seed, self.epoch = int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation stream of training epoch ``epoch``."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.n

    def _stored(self, index: int) -> Sample:
        d = self._data
        out: Sample = {"pose": d["poses"][index].copy(), "name": str(d["names"][index])}
        for side in ("src", "tgt"):
            a, b = d[f"{side}_offsets"][index], d[f"{side}_offsets"][index + 1]
            out[f"{side}_xyz"] = d[f"{side}_points"][a:b].copy()
            out[f"{side}_overlap"] = d[f"{side}_overlap"][a:b].copy()
        return out

    def __getitem__(self, index: int) -> Sample:
        if not 0 <= index < self.n:
            raise IndexError(index)
        sample = self._stored(index)
        if self.augment is None:
            return sample
        rng = np.random.default_rng([self.seed, self.epoch, index])
        opts = dict(self.augment)
        if self.sensor is not None:
            sample = sensor_shift(sample, rng, self.sensor)
        yaw_range = float(opts.pop("yaw_range_deg", 0.0))
        if yaw_range > 0:
            yaw = np.radians(rng.uniform(-yaw_range, yaw_range))
            c, s = np.cos(yaw), np.sin(yaw)
            spin = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float64)
            sample["src_xyz"] = apply_pose(spin, sample["src_xyz"])
            sample["pose"] = sample["pose"] @ spin.T
        scale_range = float(opts.pop("scale_range", 1.0))
        if scale_range > 1.0:
            sample = rescale(sample, float(np.exp(rng.uniform(-np.log(scale_range), np.log(scale_range)))))
        return paper_augment(sample, rng, **opts)


def _cache_specs(run: Mapping[str, Any]) -> list[dict[str, Any]]:
    """``{path, source, build}`` of every cache a run file's ``cached_pairs`` sections describe with a ``source``.

    A section with a list of paths lists their sources and builds in the same order.
    """
    specs = []
    for spec in (run.get("data") or {}).values():
        if not (isinstance(spec, Mapping) and spec.get("name") == "cached_pairs" and "source" in spec):
            continue
        if isinstance(spec["path"], (str, Path)):
            specs.append({"path": spec["path"], "source": spec["source"], "build": spec.get("build")})
            continue
        lists = [list(spec["path"]), list(spec["source"]), list(spec.get("build") or [None] * len(spec["path"]))]
        if len({len(x) for x in lists}) != 1:
            raise ValueError("a cached_pairs section with several paths needs one source and one build per path")
        specs += [{"path": p, "source": src, "build": b} for p, src, b in zip(*lists)]
    return specs


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Build the pair caches a run file needs (see module docstring)."""
    parser = argparse.ArgumentParser(description="build the pair caches of a training run file")
    parser.add_argument("config", help="run yaml")
    parser.add_argument("--force", action="store_true", help="rebuild caches that exist")
    args = parser.parse_args(argv)
    with open(args.config) as f:
        run = yaml.safe_load(f)
    for spec in _cache_specs(run):
        if Path(spec["path"]).is_file() and not args.force:
            print(f"{spec['path']} exists, skipped")
            continue
        build = dict(spec["build"] or {})
        build_cache(spec["source"], spec["path"], **build)
        print(f"wrote {spec['path']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
