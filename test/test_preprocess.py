"""Preprocessing (spec §2): grid subsampling, radius neighbours, pooling tables, pyramid sizes.

Checked against the conformance vectors (``<case>_canonical.npz`` counts / stack lengths and the
reference's own tables in ``<case>_kpconv_meta.npz``, conformance README §4-5) and against a
brute-force oracle on small synthetic clouds.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from regtr_core.inference.config import preset
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.preprocess import Pyramid, build_pyramid, grid_subsample, radius_neighbors

CASES = {"3dmatch": "3dmatch_pair0_seed1234", "modelnet": "modelnet_pair0_seed1234"}
MATCH_TOL = 1e-5  # m, README §5


def f32_d2(q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spec §2.3 squared distance (dx·dx + dy·dy) + dz·dz in float32, broadcasting."""
    d = (q - s).astype(np.float32)
    return (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, shared_dir):
    name = request.param
    expected = shared_dir / "conformance" / "expected"
    canon = np.load(expected / f"{CASES[name]}_canonical.npz")
    meta = np.load(expected / f"{CASES[name]}_kpconv_meta.npz")
    points = np.concatenate([canon["src_xyz"], canon["tgt_xyz"]])
    lengths = [len(canon["src_xyz"]), len(canon["tgt_xyz"])]
    pyr = build_pyramid(torch.from_numpy(points), lengths, **preset(name).pyramid_kwargs())
    # perm[l][i] = our row of the reference's level-l row i (level 0 is the input order)
    perm = [np.arange(len(points))]
    for level in range(1, len(pyr.points)):
        dist, idx = cKDTree(pyr.points[level].numpy()).query(meta[f"points_l{level}"])
        assert dist.max() <= MATCH_TOL and len(np.unique(idx)) == len(idx), f"level {level} point sets differ"
        perm.append(idx)
    return name, pyr, canon, meta, perm


def test_pyramid_structure(case):
    _, pyr, canon, _, _ = case
    levels = canon["stack_lengths"].shape[0]
    assert isinstance(pyr, Pyramid)
    assert len(pyr.points) == len(pyr.neighbors) == len(pyr.lengths) == levels
    assert len(pyr.pools) == levels - 1
    for level in range(levels):
        assert pyr.points[level].dtype == torch.float32 and pyr.points[level].shape[1] == 3
        assert pyr.neighbors[level].dtype == torch.int64 and pyr.lengths[level].dtype == torch.int64
        assert pyr.lengths[level].tolist() == canon["stack_lengths"][level].tolist()
        assert int(pyr.lengths[level].sum()) == pyr.points[level].shape[0]


def test_level0_is_the_input(case):
    _, pyr, canon, _, _ = case
    assert np.array_equal(pyr.points[0].numpy(), np.concatenate([canon["src_xyz"], canon["tgt_xyz"]]))


def test_level_points_match_reference(case):
    """Level >= 1 point sets equal the reference's (matched within 1e-5 m, one-to-one); level 1
    is computed from the input in file order, so it is bitwise identical (spec §2.2 recipe)."""
    _, pyr, _, meta, perm = case
    assert np.array_equal(pyr.points[1].numpy()[perm[1]], meta["points_l1"])
    for level in range(2, len(pyr.points)):
        diff = np.abs(pyr.points[level].numpy()[perm[level]] - meta[f"points_l{level}"]).max()
        assert diff <= MATCH_TOL


def test_table_widths_and_counts(case):
    _, pyr, canon, meta, perm = case
    for level, table in enumerate(pyr.neighbors):
        n = pyr.points[level].shape[0]
        assert table.shape == (n, meta[f"neighbors_l{level}"].shape[1])
        counts = (table.numpy() < n).sum(axis=1)[perm[level]]
        assert np.array_equal(counts, canon[f"nbr_count_l{level}"]), f"neighbour counts differ at level {level}"
    for level, table in enumerate(pyr.pools):
        n = pyr.points[level].shape[0]
        assert table.shape == (pyr.points[level + 1].shape[0], meta[f"pools_l{level}"].shape[1])
        counts = (table.numpy() < n).sum(axis=1)[perm[level + 1]]
        assert np.array_equal(counts, canon[f"pool_count_l{level}"]), f"pool counts differ at level {level}"


def _tables(pyr: Pyramid):
    """(name, queries, supports, lengths of queries, lengths of supports, table, radius) per table."""
    name = "3dmatch" if len(pyr.points) == 4 else "modelnet"
    cfg = preset(name)
    for level in range(len(pyr.points)):
        r = cfg.conv_radius_at(level)
        p, ln = pyr.points[level].numpy(), pyr.lengths[level].numpy()
        yield f"neighbors_l{level}", p, p, ln, ln, pyr.neighbors[level].numpy(), r
        if level < len(pyr.pools):
            yield (f"pools_l{level}", pyr.points[level + 1].numpy(), p, pyr.lengths[level + 1].numpy(), ln,
                   pyr.pools[level].numpy(), r)


def test_shadow_index_and_same_cloud(case):
    """Real entries first, then the shadow index (= number of supports); no cross-cloud entries."""
    _, pyr, _, _, _ = case
    for key, q, s, ql, sl, table, _ in _tables(pyr):
        shadow = s.shape[0]
        assert table.min() >= 0 and table.max() <= shadow, key
        real = table < shadow
        assert not (~real[:, :-1] & real[:, 1:]).any(), f"{key}: real entry after a shadow entry"
        q_cloud = np.repeat(np.arange(len(ql)), ql)
        s_cloud = np.append(np.repeat(np.arange(len(sl)), sl), -1)
        same = s_cloud[table] == q_cloud[:, None]
        assert (same | ~real).all(), f"{key}: neighbour from another cloud"


def test_nearest_first_canonical_order(case):
    """Within each row: f32 d² < r², ascending, exact ties ordered by support x, y, z."""
    _, pyr, _, _, _ = case
    for key, q, s, _, _, table, r in _tables(pyr):
        shadow = s.shape[0]
        real = table < shadow
        sup = np.append(s, np.full((1, 3), np.inf, np.float32), axis=0)[table]  # (n, W, 3)
        d2 = np.where(real, f32_d2(q[:, None, :], np.where(real[..., None], sup, 0)), np.inf)
        r32 = np.float32(r)
        assert (d2[real] < r32 * r32).all(), f"{key}: entry outside the radius"
        a, b = d2[:, :-1], d2[:, 1:]
        both = real[:, :-1] & real[:, 1:]
        assert (a[both] <= b[both]).all(), f"{key}: not nearest first"
        tie = both & (a == b)
        pa, pb = sup[:, :-1][tie], sup[:, 1:][tie]
        lex = (pa[:, 0] < pb[:, 0]) | ((pa[:, 0] == pb[:, 0]) & ((pa[:, 1] < pb[:, 1]) | (
            (pa[:, 1] == pb[:, 1]) & (pa[:, 2] <= pb[:, 2]))))
        assert lex.all(), f"{key}: exact ties not ordered by coordinates"


def test_neighbor_sets_match_reference_up_to_cutoff_ties(case):
    """Each row holds the reference's neighbour set, except where several supports tie exactly at
    the truncation distance (the reference's nanoflann tie order is not portable, README §5)."""
    name, pyr, _, meta, perm = case
    n_rows_differing = 0
    for key, q, s, _, _, table, _ in _tables(pyr):
        shadow = s.shape[0]
        inv_rows = perm[int(key[-1]) + (1 if key.startswith("pools") else 0)]
        supports_perm = perm[int(key[-1])]
        ref = meta[key].astype(np.int64)
        ref = np.where(ref < shadow, supports_perm[np.minimum(ref, shadow - 1)], shadow)  # to our rows
        ours = table[inv_rows]
        assert ours.shape == ref.shape, key
        differ = np.nonzero((np.sort(ours, axis=1) != np.sort(ref, axis=1)).any(axis=1))[0]
        n_rows_differing += differ.size
        for row in differ:  # only rows with an exact tie at the cut-off (a few dozen, 3DMatch only)
            assert (ours[row] < shadow).all() and (ref[row] < shadow).all(), f"{key}: non-truncated row differs"
            qpt = q[inv_rows[row]]
            cut = f32_d2(qpt, s[ours[row]]).max()
            assert cut == f32_d2(qpt, s[ref[row]]).max()
            sym = np.setxor1d(ours[row], ref[row])
            assert (f32_d2(qpt, s[sym]) == cut).all(), f"{key}: row differs beyond cut-off ties"
    if name == "modelnet":  # never truncated: identical to the reference
        assert n_rows_differing == 0


# --------------------------------------------------------------------------------------------
# brute-force oracle on small clouds with many exact ties


def brute_force(q, s, ql, sl, r, limit):
    """Spec §2.3 by definition: per query, all same-cloud supports with f32 d² < r², sorted by
    (d², x, y, z), first `limit`, width = min(limit, max count), shadow = len(s)."""
    q_cloud, s_cloud = np.repeat(np.arange(len(ql)), ql), np.repeat(np.arange(len(sl)), sl)
    d2 = f32_d2(q[:, None, :], s[None, :, :])
    r32 = np.float32(r)
    rows = []
    for i in range(len(q)):
        ok = np.nonzero((d2[i] < r32 * r32) & (s_cloud == q_cloud[i]))[0]
        order = np.lexsort((s[ok, 2], s[ok, 1], s[ok, 0], d2[i, ok]))
        rows.append(ok[order][:limit])
    width = max(len(row) for row in rows)
    out = np.full((len(q), width), len(s), dtype=np.int64)
    for i, row in enumerate(rows):
        out[i, :len(row)] = row
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("limit", [3, 12, 1000])
def test_radius_neighbors_brute_force(seed, limit):
    rng = np.random.default_rng(seed)
    # lattice points (many exact distance ties), shuffled, two clouds
    s = (rng.integers(0, 8, size=(300, 3)) * 0.01).astype(np.float32)
    q = (rng.integers(0, 8, size=(120, 3)) * 0.01 + 0.005 * (seed == 2)).astype(np.float32)
    sl, ql = [130, 170], [50, 70]
    got = radius_neighbors(q, s, ql, sl, radius=0.025, limit=limit).numpy()
    assert np.array_equal(got, brute_force(q, s, ql, sl, 0.025, limit))


def test_radius_neighbors_index_tie_rule():
    s = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], dtype=np.float32)
    q = np.zeros((1, 3), dtype=np.float32)
    canonical = radius_neighbors(q, s, [1], [4], 1.5, 2).numpy()
    by_index = radius_neighbors(q, s, [1], [4], 1.5, 2, tie_rule="index").numpy()
    assert canonical.tolist() == [[1, 3]]  # x = -1 first, then (0, -1, 0)
    assert by_index.tolist() == [[0, 1]]


def test_radius_is_strict():
    s = np.array([[0, 0, 0], [0.5, 0, 0], [0.25, 0, 0]], dtype=np.float32)
    table = radius_neighbors(s[:1], s, [1], [3], 0.5, 10).numpy()
    assert table.tolist() == [[0, 2]]  # d = 0.5 exactly is not a neighbour


def test_neighbour_search_beyond_first_candidate_batch():
    """More exact ties at the cut-off than candidates fetched at first: integer points on the
    shells |p|² = 9 and 25 (30 each), limit 40 -> the row must be re-fetched to break the ties."""
    grid = np.stack(np.meshgrid(*[np.arange(-5, 6)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    norm2 = (grid ** 2).sum(axis=1)
    s = grid[(norm2 == 0) | (norm2 == 9) | (norm2 == 25)].astype(np.float32)
    assert len(s) == 61
    s = s[np.random.default_rng(5).permutation(len(s))]
    q = np.zeros((1, 3), dtype=np.float32)
    got = radius_neighbors(q, s, [1], [len(s)], 6.0, 40).numpy()
    assert np.array_equal(got, brute_force(q, s, [1], [len(s)], 6.0, 40))


# --------------------------------------------------------------------------------------------
# grid subsampling (spec §2.2)


def test_grid_subsample_float32_voxel_boundaries():
    """0.45 in float32 falls in voxel 9 of 0.05 m in f32 arithmetic, voxel 8 with float64
    floor(p / dl): the f32 recipe must keep it separate from 0.44 (3 voxels, not 2)."""
    pts = np.array([[0.0, 0, 0], [0.44, 0, 0], [0.45, 0, 0]], dtype=np.float32)
    out = grid_subsample(pts, 0.05).numpy()
    assert out.shape == (3, 3)
    assert {tuple(p) for p in out} == {tuple(p) for p in pts}


def test_grid_subsample_barycentre_is_sequential_f32_sum_times_reciprocal():
    a, b, c = np.float32(0.0481), np.float32(0.0339), np.float32(0.0322)
    pts = np.array([[a, 0, 0], [b, 0, 0], [c, 0, 0]], dtype=np.float32)
    out = grid_subsample(pts, 0.05).numpy()
    expected = ((a + b) + c) * np.float32(1.0 / 3.0)  # not (a+b+c)/3: that differs in the last bit
    assert expected != ((a + b) + c) / np.float32(3)
    assert out.shape == (1, 3) and out[0, 0] == expected and out[0, 1] == 0 and out[0, 2] == 0


def test_grid_subsample_per_cloud_in_pyramid():
    """Voxelisation is per cloud: two identical clouds give identical level-1 sets."""
    rng = np.random.default_rng(3)
    cloud = rng.uniform(-1, 1, size=(500, 3)).astype(np.float32)
    pyr = build_pyramid(np.concatenate([cloud, cloud]), [500, 500], first_subsampling_dl=0.1,
                        conv_radius=2.5, num_layers=2, neighborhood_limits=[30, 30])
    n1 = pyr.lengths[1].tolist()
    assert n1[0] == n1[1]
    p1 = pyr.points[1].numpy()
    assert np.array_equal(p1[:n1[0]], p1[n1[0]:])
    assert np.array_equal(p1[:n1[0]], grid_subsample(cloud, 2 * 0.1 * 2.5 / 2.5).numpy())


# --------------------------------------------------------------------------------------------
# errors, devices


@pytest.mark.parametrize("points, lengths", [
    (np.zeros((0, 3), np.float32), [0]),
    (np.zeros((5, 3), np.float32), [5, 0]),
    (np.zeros((5, 2), np.float32), [5]),
    (np.array([[0, 0, np.nan]] * 4, np.float32), [2, 2]),
    (np.zeros((5, 3), np.float32), [2, 2]),
])
def test_bad_input_raises(points, lengths):
    with pytest.raises(RegistrationInputError):
        build_pyramid(points, lengths, first_subsampling_dl=0.025, conv_radius=2.5, num_layers=2,
                      neighborhood_limits=[40, 40])


def test_empty_subsample_and_bad_parameters():
    with pytest.raises(RegistrationInputError):
        grid_subsample(np.zeros((0, 3), np.float32), 0.05)
    with pytest.raises(RegistrationInputError):
        grid_subsample(np.zeros((3, 3), np.float32), 0.0)
    pts = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError):
        radius_neighbors(pts, pts, [3], [3], 0.1, 5, tie_rule="random")
    with pytest.raises(ValueError):
        build_pyramid(pts, [3], first_subsampling_dl=0.025, conv_radius=2.5, num_layers=3,
                      neighborhood_limits=[40])


DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", DEVICES)
def test_device_agnostic(device):
    """Same tables for numpy / CPU tensor / device tensor input; outputs live on the input's device."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 0.5, size=(400, 3)).astype(np.float32)
    kw = dict(first_subsampling_dl=0.025, conv_radius=2.5, num_layers=3, neighborhood_limits=[20, 20, 20])
    ref = build_pyramid(pts, [150, 250], **kw)
    got = build_pyramid(torch.from_numpy(pts).to(device), torch.tensor([150, 250]), **kw)
    for field in ("points", "neighbors", "pools", "lengths"):
        for a, b in zip(getattr(ref, field), getattr(got, field)):
            assert b.device.type == device
            assert torch.equal(a, b.cpu())
    moved = ref.to(device)
    assert all(t.device.type == device for t in moved.neighbors)


def test_open3d_candidates_are_the_kd_tree_nearest():
    """The hybrid-search candidates (k nearest within the radius, k-th distance) match cKDTree's."""
    from regtr_core.inference.preprocess import _SupportIndex

    rng = np.random.default_rng(3)
    pts = (rng.uniform(size=(3000, 3)) * [2.0, 2.0, 0.3]).astype(np.float32)
    k, radius = 12, 0.08
    last, cand = _SupportIndex(pts, "canonical", 0, len(pts)).candidates(pts, k, radius)
    dist, ref = cKDTree(pts).query(pts, k=k, distance_upper_bound=radius)
    found = np.isfinite(dist)
    assert np.array_equal(cand < len(pts), found)
    ours = np.linalg.norm(pts[np.minimum(cand, len(pts) - 1)] - pts[:, None], axis=2)
    np.testing.assert_allclose(np.sort(np.where(found, ours, 0), 1), np.sort(np.where(found, dist, 0), 1),
                               rtol=1e-6, atol=1e-7)
    full = found.all(1)
    np.testing.assert_allclose(last[full], dist[full, -1], rtol=1e-6)
    assert np.isinf(last[~full]).all()
