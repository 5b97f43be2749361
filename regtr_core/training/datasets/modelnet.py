"""ModelNet40 partial-to-partial pairs (RPM-Net / REGTR protocol, spec §11).

Sources (all give (S, 2048, 3) shape clouds + names/categories):
* ``modelnet40_ply_hdf5_2048``: PointNet's ``ply_data_{train,test}*.h5`` (``data``, ``label``) and
  ``shape_names.txt`` (needs ``h5py``);
* ``modelnet40_normal_resampled``: ``<cat>/<cat>_NNNN.txt`` (x,y,z,nx,ny,nz per line) with
  ``modelnet40_{train,test}.txt``; the first ``num_points_raw`` points of each file are used;
* an ``.npz`` with ``points`` (S, P, >=3), ``names`` (S,), ``split`` (S,) like
  ``shared/data/modelnet_airplane_2048.npz``.

Pair chain per shape (units of the shape, roughly unit sphere): copy to src and ref → crop each
by a random half-space keeping ``p_keep`` → random transform of src (Euler x,y,z ~ U[0, rot_mag°],
``R = Rx Ry Rz``, t ~ U[-trans_mag, trans_mag]³, GT pose = inverse) → resample each to ``num_points``
(717) → jitter N(0, 0.01²) clipped ±0.05 → shuffle. Deterministic mode (test/val) re-seeds the
numpy generator with the sample index before crop, transform and resample, like
``np.random.seed(sample_index)`` in the reference.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.transforms import apply_pose, invert_pose, make_pose

__all__ = [
    "ModelNetPairs",
    "MODELNET40_HALF1",
    "load_modelnet_h5",
    "load_modelnet_txt",
    "load_modelnet_npz",
    "crop_half_space",
    "random_euler_transform",
    "resample_indices",
]

# First 20 ModelNet40 categories (the reference's modelnet40_half1 = training/validation categories).
MODELNET40_HALF1 = [
    "airplane", "bathtub", "bed", "bench", "bookshelf", "bottle", "bowl", "car", "chair", "cone",
    "cup", "curtain", "desk", "door", "dresser", "flower_pot", "glass_box", "guitar", "keyboard", "lamp",
]


def _category(name: str) -> str:
    """Category of a shape name such as ``night_stand_0001`` -> ``night_stand``."""
    return name.rsplit("_", 1)[0]


def load_modelnet_h5(root: str | Path, subset: str) -> tuple[np.ndarray, list[str]]:
    """PointNet hdf5 files of ``subset`` ('train' / 'test') -> ((S, 2048, 3) float32, S category names)."""
    try:
        import h5py
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError("reading ModelNet .h5 files needs the 'h5py' package") from exc
    root = Path(root)
    files = sorted(root.glob(f"ply_data_{subset}*.h5"))
    names_file = root / "shape_names.txt"
    if not files or not names_file.is_file():
        raise ValueError(f"{root} has no ply_data_{subset}*.h5 files or no shape_names.txt")
    categories = names_file.read_text().split()
    clouds, labels = [], []
    for path in files:
        with h5py.File(path, "r") as f:
            clouds.append(np.asarray(f["data"][...], dtype=np.float32)[..., :3])
            labels.append(np.asarray(f["label"][...]).reshape(-1))
    label = np.concatenate(labels).astype(int)
    return np.concatenate(clouds), [categories[i] for i in label]


def load_modelnet_txt(root: str | Path, subset: str, num_points_raw: int = 2048) -> tuple[np.ndarray, list[str]]:
    """``modelnet40_normal_resampled`` layout -> ((S, num_points_raw, 3) float32, S shape names)."""
    root = Path(root)
    listing = root / f"modelnet40_{subset}.txt"
    if not listing.is_file():
        raise ValueError(f"{listing} does not exist")
    names = listing.read_text().split()
    clouds = []
    for name in names:
        path = root / _category(name) / f"{name}.txt"
        if not path.is_file():
            raise ValueError(f"{path} listed in {listing.name} does not exist")
        data = np.loadtxt(path, delimiter=",", dtype=np.float32, max_rows=num_points_raw)
        clouds.append(data[:, :3])
    return np.stack(clouds), names


def load_modelnet_npz(path: str | Path, subset: str) -> tuple[np.ndarray, list[str]]:
    """An npz with ``points``/``names``/``split`` -> ((S, P, 3) float32, S shape names) of ``subset``."""
    with np.load(path, allow_pickle=False) as z:
        missing = {"points", "names", "split"} - set(z.files)
        if missing:
            raise ValueError(f"{path} lacks arrays {sorted(missing)}")
        keep = z["split"] == subset
        return np.asarray(z["points"][keep][..., :3], dtype=np.float32), [str(n) for n in z["names"][keep]]


def uniform_sphere(rng: np.random.RandomState) -> np.ndarray:
    """A (3,) unit vector uniform on S² (φ ~ U[0, 2π), cos θ ~ U[-1, 1])."""
    phi = rng.uniform(0.0, 2 * np.pi)
    cos_theta = rng.uniform(-1.0, 1.0)
    sin_theta = np.sqrt(1.0 - cos_theta**2)
    return np.array([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta])


def crop_half_space(xyz: np.ndarray, p_keep: float, rng: np.random.RandomState) -> np.ndarray:
    """Boolean (N,) mask of the points kept by a random half-space crop keeping proportion ``p_keep``.

    ``(p − centroid)·u > percentile((1 − p_keep)·100)``; ``p_keep == 0.5`` uses ``> 0``.
    """
    u = uniform_sphere(rng)
    dist = (xyz - xyz.mean(axis=0)) @ u
    if p_keep == 0.5:
        return dist > 0
    return dist > np.percentile(dist, (1.0 - p_keep) * 100)


def random_euler_transform(rng: np.random.RandomState, rot_mag: float, trans_mag: float) -> np.ndarray:
    """(4, 4) pose: Euler angles x, y, z each U[0, rot_mag] degrees, R = Rx·Ry·Rz, t ~ U[−m, m]³."""
    ax, ay, az = (rng.uniform() * np.pi * rot_mag / 180.0 for _ in range(3))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    trans = rng.uniform(-trans_mag, trans_mag, 3)
    return make_pose(rx @ ry @ rz, trans)


def resample_indices(n: int, k: int, rng: np.random.RandomState) -> np.ndarray:
    """``k`` indices into ``n`` points: without replacement if ``k <= n``, else all + random repeats."""
    if k <= n:
        return rng.choice(n, k, replace=False)
    return np.concatenate([rng.permutation(n), rng.choice(n, k - n, replace=True)])


class ModelNetPairs(torch.utils.data.Dataset):
    """Partial-to-partial pairs from (S, P, 3) ModelNet clouds (see module docstring).

    Items: pair samples with ``raw`` (P, 3) = the clean uncropped cloud in the ref frame (for the
    modified Chamfer distance). ``deterministic=True`` (test/val) gives the same pair for an index
    every time; otherwise randomness comes from ``(seed, epoch, index)`` (see :meth:`set_epoch`).
    """

    def __init__(self, clouds: np.ndarray, names: Sequence[str], *, p_keep: float = 0.7,
                 num_points: int = 717, rot_mag: float = 45.0, trans_mag: float = 0.5, noise: float = 0.01,
                 noise_clip: float = 0.05, deterministic: bool = False, seed: int = 0) -> None:
        clouds = np.asarray(clouds, dtype=np.float32)
        if clouds.ndim != 3 or clouds.shape[-1] != 3 or clouds.shape[0] != len(names):
            raise ValueError(f"clouds must be (S, P, 3) with S names, got {clouds.shape} and {len(names)} names")
        if not 0.0 < p_keep <= 1.0:
            raise ValueError(f"p_keep must be in (0, 1], got {p_keep}")
        self.clouds, self.names = clouds, list(names)
        self.p_keep, self.num_points = float(p_keep), int(num_points)
        self.rot_mag, self.trans_mag = float(rot_mag), float(trans_mag)
        self.noise, self.noise_clip = float(noise), float(noise_clip)
        self.deterministic, self.seed, self.epoch = bool(deterministic), int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        """Select the random stream of the training epoch ``epoch`` (no effect when deterministic)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.names)

    def _stage_rng(self, index: int, train_rng: np.random.RandomState) -> np.random.RandomState:
        """A fresh ``RandomState(index)`` per stage in deterministic mode, else the item's stream."""
        return np.random.RandomState(index) if self.deterministic else train_rng

    def __getitem__(self, index: int) -> dict[str, Any]:
        raw = self.clouds[index]
        seed = np.random.SeedSequence([self.seed, self.epoch, index]).generate_state(1)[0]
        train_rng = np.random.RandomState(seed)
        rng = self._stage_rng(index, train_rng)
        src_keep = crop_half_space(raw, self.p_keep, rng)
        ref_keep = crop_half_space(raw, self.p_keep, rng)
        rng = self._stage_rng(index, train_rng)
        perturb = random_euler_transform(rng, self.rot_mag, self.trans_mag)
        rng = self._stage_rng(index, train_rng)
        src_idx = np.flatnonzero(src_keep)
        ref_idx = np.flatnonzero(ref_keep)
        src_idx = src_idx[resample_indices(src_idx.size, self.num_points, rng)]
        ref_idx = ref_idx[resample_indices(ref_idx.size, self.num_points, rng)]
        src = apply_pose(perturb, raw[src_idx].astype(np.float64))
        ref = raw[ref_idx].astype(np.float64)
        src = src + np.clip(rng.normal(0.0, self.noise, src.shape), -self.noise_clip, self.noise_clip)
        ref = ref + np.clip(rng.normal(0.0, self.noise, ref.shape), -self.noise_clip, self.noise_clip)
        src_order, ref_order = rng.permutation(src.shape[0]), rng.permutation(ref.shape[0])
        return {
            "src_xyz": src[src_order].astype(np.float32),
            "tgt_xyz": ref[ref_order].astype(np.float32),
            "pose": invert_pose(perturb),
            "src_overlap": ref_keep[src_idx[src_order]],
            "tgt_overlap": src_keep[ref_idx[ref_order]],
            "raw": raw.copy(),
            "name": f"{self.names[index]}#{index}",
        }


def _load(root: str | Path, subset: str, num_points_raw: int) -> tuple[np.ndarray, list[str]]:
    """Pick the loader from the layout of ``root`` (.npz file, h5 folder or txt folder)."""
    root = Path(root)
    if root.is_file() and root.suffix == ".npz":
        return load_modelnet_npz(root, subset)
    if root.is_dir() and any(root.glob("ply_data_*.h5")):
        return load_modelnet_h5(root, subset)
    if root.is_dir() and (root / f"modelnet40_{subset}.txt").is_file():
        return load_modelnet_txt(root, subset, num_points_raw)
    raise ValueError(f"{root} is neither a ModelNet .npz, a modelnet40_ply_hdf5_2048 nor a "
                     "modelnet40_normal_resampled folder")


@register_dataset("modelnet")
def build_modelnet(root: str | Path, split: str = "train", categories: Sequence[str] | None = None,
                   num_points_raw: int = 2048, max_shapes: int | None = None, **kwargs: Any) -> ModelNetPairs:
    """ModelNet pairs from any supported layout.

    ``split``: 'train' (random pairs) or 'test'/'val' (deterministic pairs drawn from the files' test
    subset). ``categories``: keep only these (default: all). ``kwargs`` go to :class:`ModelNetPairs`.
    """
    if split not in ("train", "test", "val"):
        raise ValueError(f"split must be 'train', 'test' or 'val', got {split!r}")
    clouds, names = _load(root, "train" if split == "train" else "test", num_points_raw)
    if categories is not None:
        wanted = set(categories)
        keep = [i for i, n in enumerate(names) if _category(n) in wanted or n in wanted]
        clouds, names = clouds[keep], [names[i] for i in keep]
    if max_shapes is not None:
        clouds, names = clouds[:max_shapes], names[:max_shapes]
    kwargs.setdefault("deterministic", split != "train")
    return ModelNetPairs(clouds, names, **kwargs)


register_dataset("modelnet_h5")(build_modelnet)
register_dataset("modelnet_txt")(build_modelnet)
register_dataset("modelnet_npz")(build_modelnet)
