"""KPConv point pyramid for REGTR: grid subsampling, radius neighbours, pooling tables (spec §2).

Everything is computed on the CPU with numpy + Open3D's fixed-radius search in float32 exactly as
the authors' CPU preprocessor (spec §2.2, §2.3); results are returned as torch tensors on the device
of the input.  Coordinates are in input units (metres for the official presets), frames are
untouched (level 0 is the raw input).

Neighbour tables (spec §2.3), per cloud only (never across the stacked clouds):

* squared distance in f32, ``d² = (dx·dx + dy·dy) + dz·dz``; a support is a neighbour iff
  ``d² < r²`` with ``r² = f32(r)·f32(r)``;
* nearest first; exact ties in f32 d² broken by ``tie_rule``:
  ``"canonical"`` (default, the strict conformance target) = support coordinates x, y, z
  ascending; ``"index"`` = global support index ascending;
* width = min(limit, largest neighbour count of the call); missing entries hold the shadow index
  = number of support points of the call; indices are global rows of the stacked support array.

Candidates come from Open3D's hybrid search (the k nearest supports within a slightly inflated
radius, k slightly above the limit; a voxel-hash index, faster than a KD-tree here), are then
filtered and ordered by one packed int64 key per candidate
(f32 d² bits, tie-break rank), fully vectorised.  The clouds of a call are processed one after the
other (threads per cloud only contend with Open3D's own).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np
import torch

from regtr_core.inference.arrays import column_max, column_min
from regtr_core.errors import RegistrationInputError

ArrayLike = Union[np.ndarray, torch.Tensor]

TIE_RULES = ("canonical", "index")

# Candidate search uses Open3D's f32 squared distances up to (r·(1 + _INFLATE))²; the exact f32
# test d² < r² is applied afterwards.  f32 rounding moves d² by a few ulp (~1e-7 relative).
_INFLATE = 1e-4
# Candidates fetched per query beyond the limit at first (rows that need more are fetched again,
# see _SupportIndex.neighbors).
_EXTRA_CANDIDATES = 2
# Sort key of an empty slot: high word above every f32 d² bit pattern (reads back as NaN), low
# word = the shadow rank m (see _SupportIndex.sorted_keys).
_EMPTY_HI = np.int64(0x7FFFFFFF) << 32


@dataclass
class Pyramid:
    """Stacked multi-level point pyramid (clouds ordered [src_0..src_{B-1}, tgt_0..tgt_{B-1}]).

    points[l]:    (n_l, 3) float32 level-l points (level 0 = the input, same order).
    neighbors[l]: (n_l, W_l) int64 global rows of points[l], nearest first; shadow = n_l.
    pools[l]:     (n_{l+1}, W) int64 rows of points[l] around each level-(l+1) point; shadow = n_l
                  (levels 0 .. L-2).
    lengths[l]:   (2B,) int64 points per cloud at level l.
    """

    points: list[torch.Tensor]
    neighbors: list[torch.Tensor]
    pools: list[torch.Tensor]
    lengths: list[torch.Tensor]

    def to(self, device: Union[str, torch.device]) -> "Pyramid":
        """Copy of the pyramid with every tensor on ``device``."""
        return Pyramid(*[[t.to(device) for t in tables]
                         for tables in (self.points, self.neighbors, self.pools, self.lengths)])


# ---------------------------------------------------------------------------------------------
# input handling

def _as_points(points: ArrayLike, name: str) -> np.ndarray:
    """(N, 3) float32 C-contiguous numpy copy/view of ``points``; raise on bad shape / values."""
    if isinstance(points, torch.Tensor):
        points = points.detach().to("cpu", torch.float32).numpy()
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise RegistrationInputError(f"{name} must have shape (N, 3), got {tuple(arr.shape)}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise RegistrationInputError(f"{name} must be numeric, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.isfinite(arr).all():
        raise RegistrationInputError(f"{name} contains NaN or infinite coordinates")
    return arr


def _as_lengths(lengths: Union[Sequence[int], ArrayLike], total: int, name: str) -> np.ndarray:
    """(C,) int64 per-cloud point counts; each > 0, summing to ``total``."""
    if isinstance(lengths, torch.Tensor):
        lengths = lengths.detach().cpu().numpy()
    arr = np.asarray(lengths)
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
        raise RegistrationInputError(f"{name} must be a non-empty 1-D sequence of integers, got {lengths!r}")
    arr = arr.astype(np.int64)
    if (arr <= 0).any():
        raise RegistrationInputError(f"{name} must all be positive (an input cloud is empty): {arr.tolist()}")
    if int(arr.sum()) != total:
        raise RegistrationInputError(f"{name} sum to {int(arr.sum())} but there are {total} points")
    return arr


def _device_of(points: ArrayLike) -> torch.device:
    return points.device if isinstance(points, torch.Tensor) else torch.device("cpu")


# ---------------------------------------------------------------------------------------------
# grid subsampling (spec §2.2)

def _grid_subsample_np(points: np.ndarray, dl: float) -> np.ndarray:
    """Barycentres of the occupied voxels of one cloud, bitwise as the CPU reference (f32).

    points: (N, 3) float32, N > 0.  Returns (M, 3) float32 in ascending voxel-key order.
    """
    dl32 = np.float32(dl)
    inv = np.float32(1.0) / dl32
    origin = np.floor(column_min(points) * inv) * dl32
    cell = np.floor((points - origin) / dl32).astype(np.int64)
    extent = column_max(cell) + 1
    keys = cell[:, 0] + extent[0] * (cell[:, 1] + extent[1] * cell[:, 2])
    _, voxel, count = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((count.size, 3), dtype=np.float32)
    for axis in range(3):  # np.add.at accumulates sequentially in input order, in float32
        np.add.at(sums[:, axis], voxel, points[:, axis])
    return sums * (1.0 / count).astype(np.float32)[:, None]


def grid_subsample(points: ArrayLike, dl: float) -> torch.Tensor:
    """Voxel-grid subsampling of ONE cloud (spec §2.2: f32, barycentre per occupied voxel).

    points: (N, 3) float32, any frame; dl: voxel size (same units).
    Returns (M, 3) float32 barycentres, same frame, on the input's device; the order (ascending
    voxel key) is implementation defined.
    """
    pts = _as_points(points, "points")
    if pts.shape[0] == 0:
        raise RegistrationInputError("cannot subsample an empty point cloud")
    if not (np.isfinite(dl) and dl > 0):
        raise RegistrationInputError(f"voxel size must be a positive number, got {dl}")
    return torch.from_numpy(_grid_subsample_np(pts, dl)).to(_device_of(points))


# ---------------------------------------------------------------------------------------------
# radius neighbours (spec §2.3)

class _SupportIndex:
    """Search structure over ONE cloud's support points (reused by several queries).

    supports: (m, 3) float32, rows ``offset .. offset+m-1`` of a stacked array whose empty-slot
    (shadow) index is ``shadow``.  Holds the Open3D search index, the x/y/z columns with a NaN sentinel row m,
    the tie-break rank of every support (``rank[m] = m``) and the global row of every rank
    (``global_row[m] = shadow``).
    """

    def __init__(self, supports: np.ndarray, tie_rule: str, offset: int, shadow: int) -> None:
        m = supports.shape[0]
        self.size = m
        self.supports = np.ascontiguousarray(supports, dtype=np.float32)
        self._search: tuple[float, object] | None = None  # (radius, open3d hybrid index)
        self.cols = tuple(np.append(supports[:, axis], np.float32(np.nan)) for axis in range(3))
        if tie_rule == "canonical":
            order = np.lexsort((supports[:, 2], supports[:, 1], supports[:, 0]))
        else:
            order = np.arange(m)
        self.rank = np.empty(m + 1, dtype=np.int64)
        self.rank[order] = np.arange(m)
        self.rank[m] = m
        self.global_row = np.append(order + offset, shadow)

    def sorted_keys(self, q: np.ndarray, cand: np.ndarray, r2: np.float32) -> np.ndarray:
        """Row-sorted int64 keys ``(f32 d² bits) << 32 | rank`` of the candidates.

        q: (n, 3) f32 queries; cand: (n, k) int64 support rows (m = missing).
        Non-neighbours (d² >= r², missing) get ``_EMPTY_HI | m`` and sort last.
        """
        x, y, z = self.cols
        d2 = np.square(q[:, 0:1] - x[cand])  # (dx·dx + dy·dy) + dz·dz, f32
        d2 += np.square(q[:, 1:2] - y[cand])
        d2 += np.square(q[:, 2:3] - z[cand])
        keys = d2.view(np.uint32).astype(np.int64)
        keys <<= 32
        keys |= self.rank[cand]
        keys[~(d2 < r2)] = _EMPTY_HI | self.size  # the NaN sentinel compares False
        keys.sort(axis=1)
        return keys

    def candidates(self, q: np.ndarray, k: int, search_r: float) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest supports within ``search_r`` of each (n, 3) f32 query: (n, k) int64 rows
        (m = missing) and the (n,) float64 distance of the k-th one (inf when fewer were found)."""
        import open3d.core as o3c  # imported on first use: it takes ~0.6 s

        if self._search is None or self._search[0] != search_r:
            index = o3c.nns.NearestNeighborSearch(o3c.Tensor(self.supports))
            index.hybrid_index(search_r)
            self._search = (search_r, index)
        rows, d2, found = (t.numpy() for t in self._search[1].hybrid_search(
            o3c.Tensor(np.ascontiguousarray(q, dtype=np.float32)), search_r, k))
        cand = np.where(rows >= 0, rows, self.size).astype(np.int64, copy=False)
        last = np.where(found >= k, np.sqrt(d2[:, -1].astype(np.float64)), np.inf)
        return last, cand

    def neighbors(self, q: np.ndarray, radius: float, limit: int) -> np.ndarray:
        """Nearest-first neighbours: (n, w) int64 global support rows, shadow in empty slots,
        w = min(limit, largest neighbour count of these queries).

        q: (n, 3) f32 queries of the same cloud.  Candidates are the k nearest supports
        (:meth:`candidates`) within a slightly inflated radius, then filtered and ordered by the
        exact f32 rule.  A row is final once all its in-range supports were fetched, or once its
        limit-th f32 d² is clearly below the distance of the last fetched candidate (no unfetched
        support can reach or tie it); other rows are fetched again with twice as many candidates.
        """
        n, m = q.shape[0], self.size
        r32 = np.float32(radius)
        r2 = r32 * r32
        search_r = float(r32) * (1.0 + _INFLATE)
        k = min(limit + _EXTRA_CANDIDATES, m)
        width = min(limit, k)
        last, cand = self.candidates(q, k, search_r)
        keys = self.sorted_keys(q, cand, r2)
        out = np.full((n, limit), _EMPTY_HI | m, dtype=np.int64)
        out[:, :width] = keys[:, :width]
        rows = np.arange(n)
        while k < m:
            kth_d2 = (keys[:, width - 1] >> 32).astype(np.uint32).view(np.float32)  # NaN if empty
            unsure = np.isfinite(last) & ~(kth_d2.astype(np.float64) < last * last * (1.0 - 1e-5))
            rows = rows[unsure]
            if not rows.size:
                break
            k = min(2 * k, m)
            width = min(limit, k)
            last, cand = self.candidates(q[rows], k, search_r)
            keys = self.sorted_keys(q[rows], cand, r2)
            out[rows, :width] = keys[:, :width]
        width = int(np.count_nonzero((out < _EMPTY_HI).any(axis=0)))  # rows are sorted
        return self.global_row[out[:, :width] & 0xFFFFFFFF]


def _stack_tables(tables: list[np.ndarray], shadow: int) -> np.ndarray:
    """Per-cloud tables of global rows -> one (sum n, W) int64 table, W = widest, padded with shadow."""
    width = max(t.shape[1] for t in tables)
    out = np.full((sum(t.shape[0] for t in tables), width), shadow, dtype=np.int64)
    row = 0
    for t in tables:
        out[row:row + t.shape[0], :t.shape[1]] = t
        row += t.shape[0]
    return out


def _offsets(lengths: Sequence[int]) -> list[int]:
    """Global row of the first point of every cloud."""
    return [0] + np.cumsum(lengths)[:-1].tolist()


def _split(points: np.ndarray, lengths: np.ndarray) -> list[np.ndarray]:
    """Stacked (N, 3) array -> list of per-cloud views."""
    return np.split(points, np.cumsum(lengths)[:-1])


def radius_neighbors(queries: ArrayLike, supports: ArrayLike, q_lengths: Sequence[int],
                     s_lengths: Sequence[int], radius: float, limit: int,
                     tie_rule: str = "canonical") -> torch.Tensor:
    """Nearest-first radius neighbours per cloud of stacked clouds (spec §2.3).

    queries: (Nq, 3) float32 stacked per cloud as ``q_lengths``; supports: (Ns, 3) float32 stacked
    as ``s_lengths`` (same clouds in the same order, same frame); radius: search radius (strict
    f32 ``d² < r²``); limit: most neighbours kept per query.
    Returns (Nq, W) int64 global support rows, W = min(limit, largest count), nearest first (ties
    by ``tie_rule``), shadow index Ns in empty slots, on the queries' device.
    """
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")
    if int(limit) < 1:
        raise ValueError(f"limit must be >= 1, got {limit}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive number, got {radius}")
    q = _as_points(queries, "queries")
    s = _as_points(supports, "supports")
    ql = _as_lengths(q_lengths, q.shape[0], "q_lengths")
    sl = _as_lengths(s_lengths, s.shape[0], "s_lengths")
    if ql.size != sl.size:
        raise RegistrationInputError(f"{ql.size} query clouds but {sl.size} support clouds")

    shadow = s.shape[0]

    def task(q_c: np.ndarray, s_c: np.ndarray, offset: int) -> np.ndarray:
        return _SupportIndex(s_c, tie_rule, offset, shadow).neighbors(q_c, float(radius), int(limit))

    items = list(zip(_split(q, ql), _split(s, sl), _offsets(sl)))
    tables = [task(*item) for item in items]
    return torch.from_numpy(_stack_tables(tables, shadow)).to(_device_of(queries))


# ---------------------------------------------------------------------------------------------
# pyramid

def _level_radius(first_subsampling_dl: float, conv_radius: float, level: int) -> float:
    """Conv / pooling search radius r_l of level ``level`` (spec §2.1, Python double)."""
    return first_subsampling_dl * conv_radius * 2 ** level


def _cloud_levels(points: np.ndarray, dls: Sequence[float]) -> list[np.ndarray]:
    """Grid-subsampling cascade of ONE cloud: [points, level 1, ...]."""
    levels = [points]
    for dl in dls:
        levels.append(_grid_subsample_np(levels[-1], dl))
    return levels


def _cloud_tables(levels: list[np.ndarray], offsets: list[int], shadows: list[int], radii: Sequence[float],
                  limits: Sequence[int], tie_rule: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Neighbour and pooling tables of ONE cloud (global rows): offsets / shadows per level."""
    neighbors, pools = [], []
    for level, (radius, limit) in enumerate(zip(radii, limits)):
        index = _SupportIndex(levels[level], tie_rule, offsets[level], shadows[level])
        neighbors.append(index.neighbors(levels[level], radius, limit))
        if level + 1 < len(levels):
            pools.append(index.neighbors(levels[level + 1], radius, limit))
    return neighbors, pools


def build_pyramid(points: ArrayLike, lengths: Sequence[int], *, first_subsampling_dl: float,
                  conv_radius: float, num_layers: int, neighborhood_limits: Sequence[int],
                  tie_rule: str = "canonical") -> Pyramid:
    """Build the KPConv pyramid of stacked clouds (spec §2).

    points: (N, 3) float32 clouds stacked as ``lengths`` ([src_0..src_{B-1}, tgt_0..tgt_{B-1}]),
    input units; level 0 is this input unchanged.  Level l+1 = per-cloud grid subsampling of
    level l with voxel ``2·r_l/conv_radius``; neighbours and pools of level l use radius
    ``r_l = first_subsampling_dl·conv_radius·2^l`` and ``neighborhood_limits[l]``.
    Returns a :class:`Pyramid` on the input's device.
    """
    if num_layers < 1 or len(neighborhood_limits) < num_layers:
        raise ValueError(f"need num_layers >= 1 and one neighbourhood limit per level, got "
                         f"num_layers={num_layers}, neighborhood_limits={list(neighborhood_limits)}")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")
    device = _device_of(points)
    pts = _as_points(points, "points")
    lens = _as_lengths(lengths, pts.shape[0], "lengths")
    radii = [_level_radius(first_subsampling_dl, conv_radius, level) for level in range(num_layers)]
    dls = [2.0 * r / conv_radius for r in radii[:-1]]
    limits = [int(v) for v in neighborhood_limits[:num_layers]]
    clouds = [_cloud_levels(p, dls) for p in _split(pts, lens)]
    level_lens = [np.array([c[level].shape[0] for c in clouds], dtype=np.int64) for level in range(num_layers)]
    level_pts = [pts] + [np.concatenate([c[level] for c in clouds]) for level in range(1, num_layers)]
    offsets = [_offsets(n) for n in level_lens]  # [level][cloud]
    shadows = [int(n.sum()) for n in level_lens]
    items = [(levels, [o[c] for o in offsets], shadows, radii, limits, tie_rule) for c, levels in enumerate(clouds)]
    tables = [_cloud_tables(*item) for item in items]
    neighbors = [_stack_tables([t[0][level] for t in tables], shadows[level]) for level in range(num_layers)]
    pools = [_stack_tables([t[1][level] for t in tables], shadows[level]) for level in range(num_layers - 1)]

    def to_torch(arrays: list[np.ndarray]) -> list[torch.Tensor]:
        return [torch.from_numpy(a).to(device) for a in arrays]

    return Pyramid(points=to_torch(level_pts), neighbors=to_torch(neighbors), pools=to_torch(pools),
                   lengths=to_torch(level_lens))
