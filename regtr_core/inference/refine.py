"""Optional local refinement of a REGTR pose: robust point-to-plane ICP on the network's input clouds.

REGTR's pose is one weighted Kabsch fit of coarsest-level correspondences, so its precision is a
fraction of the coarsest voxel (metres for a LiDAR sweep at a few hundred keypoints).  Models whose
checkpoint metadata asks for it (the bundled default) therefore polish the pose with a few
point-to-plane ICP iterations on the level-0 clouds the network already saw; the official presets
never do (conformance), and ``Registrar.register(..., refine=False)`` turns it off.

Algorithm (all lengths in the network's units, so one setting serves every input scale):

* target normals: PCA of each target point's ``NORMAL_NEIGHBOURS`` nearest neighbours;
* ``iterations`` Gauss-Newton steps; step ``i`` pairs the transformed source points with their nearest
  target point within ``d_i`` (``d`` shrinks geometrically from ``max_distance`` to ``min_distance``),
  weights the point-to-plane residual ``r = n . (T p - q)`` with a Geman-McClure kernel of scale
  ``d_i / 3`` and solves the damped 6x6 normal equations (rotation first, small-angle update);
* the refined pose is kept only when it explains more of the source than the initial pose
  (:func:`inlier_fraction` at ``min_distance``); otherwise the initial pose is returned unchanged.
  The returned pose also reports how tightly those inliers sit (:func:`inlier_stats`) and how well
  they pin the translation down (:func:`translation_conditioning`), evidence of the pair-mode acceptance
  rule (:mod:`regtr_core.inference.acceptance`).

:func:`polish_best` runs this from several seeds (robust fits of the network's correspondences and, in
odometry, a motion prediction) on one target index and keeps the result that explains most of the source,
less an optional penalty (the registrar's: the free-space violation of the pose, :mod:`regtr_core.inference.free_space`);
the registrar's search counts the fit of the source's points off the ground only (:mod:`regtr_core.inference.off_ground`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional, Sequence, Union

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from regtr_core.inference.arrays import finite_row_mask

NORMAL_NEIGHBOURS = 8
_DAMPING = 1e-6
#: seeds closer than this rotation (degrees) and a tenth of the last gate are polished once (polish_best)
SAME_SEED_DEG = 0.5
#: polished poses closer than this rotation (degrees) and the last gate have converged to one pose (polish_best)
AGREE_DEG = 2.0
#: polished poses farther apart than this many last gates or this rotation (degrees) are rivals: distinct fits of
#: the clouds, whose score difference is the returned pose's ``rival_margin`` (polish_best)
RIVAL_GATES, RIVAL_DEG = 2.0, 10.0
#: at most this many near ties besides the returned pose (polish_best's ``tie_band``)
MAX_NEAR_TIES = 3
#: ICP gates up to this many last gates query the target by fixed-radius search (TargetIndex: faster there, measured
#: on real fragments up to about 2.75; PERFORMANCE.md)
BOUNDED_SEARCH_GATES = 2.75
#: ICP steps at gates wider than this many last gates use every WIDE_GATE_STRIDE-th source point only: a wide gate
#: moves the pose a long way, and half the points fix that move as well (chosen on validation and training scenes)
WIDE_GATES = 3.0
WIDE_GATE_STRIDE = 2
#: User-facing switch of the refinement (CLI ``--refine``, node / pipeline parameter ``refine``).
REFINE_MODES = ("auto", "on", "off")


def refine_flag(mode: str) -> Optional[bool]:
    """``"auto"`` -> None (as the checkpoint's metadata says), ``"on"`` -> True, ``"off"`` -> False."""
    if mode not in REFINE_MODES:
        raise ValueError(f"refine must be one of {REFINE_MODES}, got {mode!r}")
    return None if mode == "auto" else mode == "on"


@dataclass(frozen=True)
class RefineResult:
    """pose (4, 4) float64 source -> target (refined, or the initial pose when refinement did not
    help); accepted: whether the refined pose was kept; fitness_before / fitness_after: fraction of
    source points with a target point within ``min_distance`` under the initial / refined pose;
    inlier_rms_ratio: root mean square distance of those inliers of the returned pose to their
    nearest target point, divided by ``min_distance`` (in [0, 1]; 1.0 without inliers);
    translation_conditioning: :func:`translation_conditioning` of the returned pose (0.0 when too small
    clouds skipped the refinement); seeds_agree: :func:`polish_best` ran from two or more seeds and the other
    witness seeds' runs all ended within ``AGREE_DEG`` and the last gate of this pose (False for a single
    seed); rival_margin: :func:`polish_best`'s score of this pose less the best score of a run that ended at a
    rival pose (``RIVAL_GATES`` / ``RIVAL_DEG`` away; inf when no run did): how clearly the clouds fit here rather
    than elsewhere; near_ties: with :func:`polish_best`'s ``tie_band``, (seed index, result) of each run that ended at a
    rival pose scoring within ``tie_band`` of this one, best first, each pose a rival of this one and of every
    earlier tie, at most ``MAX_NEAR_TIES``; a tie's ``rival_margin`` is its score less this one's (at most 0)."""

    pose: np.ndarray
    accepted: bool
    fitness_before: float
    fitness_after: float
    inlier_rms_ratio: float = 1.0
    translation_conditioning: float = 0.0
    seeds_agree: bool = False
    rival_margin: float = float("inf")
    near_ties: tuple[tuple[int, "RefineResult"], ...] = ()

    @property
    def fitness(self) -> float:
        """Inlier fraction of the returned pose."""
        return self.fitness_after if self.accepted else self.fitness_before


class TargetIndex:
    """Nearest-neighbour index of an (M, 3) target cloud, queried like ``cKDTree.query(points, k=1,
    distance_upper_bound=d)``: (N,) distances (inf beyond ``d`` and for non-finite points) and (N,) indices
    (M there). It is Open3D's k-NN search (nanoflann), which answers the ICP's queries of a few thousand points
    about twice as fast as ``cKDTree``; the nearest point within ``d`` is the nearest point, when it lies
    within ``d``. With ``bounded_radius``, queries whose ``d`` is at most that radius go to Open3D's fixed-radius
    (hybrid) search instead, which looks only at the grid cells around each point: three to four times faster
    than the k-NN search for the ICP's last gates, and slower for wide ones."""

    def __init__(self, tgt: np.ndarray, bounded_radius: Optional[float] = None) -> None:
        import open3d as o3d

        self._tensor = o3d.core.Tensor
        points = self._tensor(np.ascontiguousarray(tgt, dtype=np.float64))
        self._search = o3d.core.nns.NearestNeighborSearch(points)
        self._search.knn_index()
        self._bounded = None
        if bounded_radius is not None and bounded_radius > 0 and len(tgt):
            self._bounded = (float(bounded_radius), o3d.core.nns.NearestNeighborSearch(points))
            self._bounded[1].hybrid_index(float(bounded_radius))
        self._size = len(tgt)

    def query(self, points: np.ndarray, k: int = 1,
              distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(distances, indices) of the nearest target point of each of the (N, 3) ``points``."""
        if k != 1:
            raise ValueError("TargetIndex answers nearest-neighbour queries only (k=1)")
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        finite = finite_row_mask(points)  # a non-finite point (a diverged pose) has no neighbour
        everywhere = bool(finite.all())
        if not finite.any():
            return np.full(len(points), np.inf), np.full(len(points), self._size, dtype=np.int64)
        query = self._tensor(np.ascontiguousarray(points if everywhere else points[finite]))
        if self._bounded is not None and distance_upper_bound <= self._bounded[0]:
            found, dist2, _ = self._bounded[1].hybrid_search(query, float(distance_upper_bound), 1)
            found, dist2 = found.numpy()[:, 0], dist2.numpy()[:, 0]
            missing = found < 0
            found[missing], dist2[missing] = self._size, np.inf
        else:
            found, dist2 = (t.numpy()[:, 0] for t in self._search.knn_search(query, 1))
        if everywhere:
            dist, idx = np.sqrt(dist2), found.astype(np.int64, copy=False)
        else:
            dist, idx = np.full(len(points), np.inf), np.full(len(points), self._size, dtype=np.int64)
            dist[finite], idx[finite] = np.sqrt(dist2), found
        beyond = ~(dist < distance_upper_bound)
        dist[beyond], idx[beyond] = np.inf, self._size
        return dist, idx


def target_normals(tgt: np.ndarray) -> np.ndarray:
    """(M, 3) float64 unit normals (sign arbitrary) of the (M, 3) target points: the smallest-eigenvalue axis
    of the covariance of their ``NORMAL_NEIGHBOURS`` nearest points (Open3D's estimate_normals, as
    :func:`pca_normals` computes it, faster)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(tgt, dtype=np.float64)))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(min(NORMAL_NEIGHBOURS, len(tgt))))
    return np.asarray(cloud.normals)


def pca_normals(tree: cKDTree, cloud: np.ndarray, at: np.ndarray, neighbours: int) -> np.ndarray:
    """(K, 3) unit normals at the (K, 3) points ``at``: the smallest-eigenvalue axis of the covariance of
    their ``neighbours`` nearest points of ``cloud`` (M, 3; ``tree`` is its index), same frame."""
    k = min(neighbours, len(cloud))
    _, idx = tree.query(at, k=k, workers=-1)
    nbrs = cloud[idx.reshape(len(at), k)]
    centred = nbrs - nbrs.mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))[1][:, :, 0]


def inlier_fraction(tree: cKDTree, src: np.ndarray, pose: np.ndarray, distance: float) -> float:
    """Fraction of (N, 3) source points that land within ``distance`` of a target point under pose."""
    return inlier_stats(tree, src, pose, distance)[0]


def inlier_stats(tree: cKDTree, src: np.ndarray, pose: np.ndarray, distance: float) -> tuple[float, float]:
    """(inlier fraction, inlier RMS ratio) of (N, 3) source points under ``pose``: the fraction landing
    within ``distance`` of a target point, and the root mean square of those distances over ``distance``
    (1.0 when none lands)."""
    return _pose_evidence(tree, None, src, pose, distance)[:2]


def translation_conditioning(tree: cKDTree, normals: np.ndarray, src: np.ndarray, pose: np.ndarray,
                             distance: float) -> float:
    """How well the point-to-plane inliers of ``pose`` fix its translation, in [0, 1]: the smallest over the
    largest eigenvalue of ``sum n n^T`` over the (N, 3) source points that land within ``distance`` of a
    target point (``normals``: the (M, 3) target normals, ``tree`` its index). Near 0 when every matched
    surface is parallel to one direction (a corridor, a floor alone): the clouds can slide along it and
    the pose is not determined there. 0.0 with fewer than 3 inliers."""
    return _pose_evidence(tree, normals, src, pose, distance)[2]


def _pose_evidence(tree: Union[cKDTree, TargetIndex], normals: Optional[np.ndarray], src: np.ndarray, pose: np.ndarray,
                   distance: float) -> tuple[float, float, float]:
    """(inlier fraction, inlier RMS ratio, translation conditioning) of ``pose`` from one nearest-neighbour
    query (:func:`inlier_stats`, :func:`translation_conditioning`; conditioning 0.0 without ``normals``)."""
    moved = src @ pose[:3, :3].T + pose[:3, 3]
    dist, idx = tree.query(moved, k=1, distance_upper_bound=distance)
    found = np.isfinite(dist)
    inliers = dist[found]
    fraction = float(inliers.size / max(len(dist), 1))
    rms = float(np.sqrt(np.mean(inliers ** 2)) / distance) if inliers.size else 1.0
    if normals is None or inliers.size < 3:
        return fraction, rms, 0.0
    n = normals[idx[found]]
    eig = np.linalg.eigvalsh(n.T @ n)
    return fraction, rms, float(eig[0] / eig[2]) if eig[2] > 0 else 0.0


def point_to_plane_icp(src: np.ndarray, tgt: np.ndarray, init: np.ndarray, max_distance: float,
                       min_distance: float, iterations: int = 15) -> RefineResult:
    """Refine ``init`` (4, 4) source -> target with robust point-to-plane ICP.

    src (N, 3) source frame, tgt (M, 3) target frame (same units as the distances);
    max_distance / min_distance: correspondence gate of the first / last iteration (> 0).
    Clouds too small to fit normals and a pose (fewer than 6 source or ``NORMAL_NEIGHBOURS`` target
    points) return ``init`` unchanged with ``accepted=False``.
    """
    return polish_best(src, tgt, [init], max_distance, min_distance, iterations)[1]


def shifted_poses(pose: np.ndarray, directions: np.ndarray, distances: Sequence[float]) -> list[np.ndarray]:
    """(4, 4) ``pose`` moved by each of ``distances`` back and forth along each unit row of ``directions`` (K, 3)
    (the frame of the pose's translation), in that order: direction, distance, then -/+; seeds of a search."""
    moved = []
    for direction in np.asarray(directions, dtype=np.float64):
        for distance in distances:
            for sign in (-1.0, 1.0):
                seed = pose.copy()
                seed[:3, 3] += sign * float(distance) * direction
                moved.append(seed)
    return moved


def run_score(fit: RefineResult, penalty: Optional[Callable[[np.ndarray], float]],
              fit_of: Optional[Callable[[np.ndarray], float]] = None) -> float:
    """:func:`polish_best`'s score of one run: the fraction of the source it explains (``fit_of(fit.pose)`` when
    given: the fraction of the scored points, else ``fit.fitness``) less ``penalty(fit.pose)`` when given; -inf when
    it explains none of the source (a seed moved off the target that matched nothing and stayed put: with nothing
    matched it has nothing to violate either, and its 0 would beat real fits that the penalty puts just below 0), and
    then neither ``fit_of`` nor the penalty is evaluated."""
    if not fit.fitness > 0:
        return -np.inf
    explained = fit.fitness if fit_of is None else fit_of(fit.pose)
    return explained - (0.0 if penalty is None else penalty(fit.pose))


def polish_best(src: np.ndarray, tgt: np.ndarray, seeds: Sequence[np.ndarray], max_distance: float,
                min_distance: float, iterations: int = 15,
                penalty: Optional[Callable[[np.ndarray], float]] = None,
                witnesses: Optional[Sequence[int]] = None, tie_band: float = 0.0,
                scored: Optional[np.ndarray] = None) -> tuple[int, RefineResult]:
    """:func:`point_to_plane_icp` from every (4, 4) seed (source -> target) on one target index.

    Returns the index of the seed whose result scores best and that result. The score is the fraction of the
    source it explains (``RefineResult.fitness``) minus ``penalty(pose)`` when given (the registrar's: its
    free-space violation, weighted; :func:`run_score`); ``scored``: (K,) indices of the source points whose fraction
    explained counts instead (the registrar's search: the points off the ground, :mod:`regtr_core.inference.off_ground`;
    the result's evidence stays that of all points); the earlier seed wins ties. A run that explains none of the
    source scores -inf: it neither wins (unless no run explains anything: then the first seed's result is returned)
    nor rivals. The result comes with ``seeds_agree`` set when
    the runs of the ``witnesses`` (seed indices; default: all seeds) other than the returned one, at least one,
    all end within ``AGREE_DEG`` and ``min_distance`` of it: independent starts that converge to one pose are
    evidence that the pose is pinned down, where a pose free to slide along a corridor stays wherever each start
    put it. A seed within ``SAME_SEED_DEG`` and a tenth of ``min_distance`` of an earlier one, and a run that
    comes within ``AGREE_DEG`` and ``min_distance`` of an earlier one after any ICP step, share that run's
    result (and agree with it). ``rival_margin``: the returned score less the best score of the runs that ended
    at a rival pose (farther than ``RIVAL_GATES`` last gates or ``RIVAL_DEG``; inf without one). ``tie_band`` > 0:
    the result's ``near_ties`` lists the rival poses that score within it (``RefineResult``).
    """
    if not (max_distance > 0 and min_distance > 0):
        raise ValueError(f"ICP distances must be positive, got {max_distance}, {min_distance}")
    if not seeds:
        raise ValueError("polish_best needs at least one seed pose")
    src64 = np.asarray(src, dtype=np.float64)
    tgt64 = np.asarray(tgt, dtype=np.float64)
    inits = [np.asarray(seed, dtype=np.float64) for seed in seeds]
    if len(src64) < 6 or len(tgt64) < NORMAL_NEIGHBOURS:
        return 0, RefineResult(pose=inits[0].copy(), accepted=False, fitness_before=0.0, fitness_after=0.0)
    tree = TargetIndex(tgt64, bounded_radius=BOUNDED_SEARCH_GATES * min_distance)
    normals = target_normals(tgt64)
    results = _icp_runs(src64, tgt64, tree, normals, inits, max_distance, min_distance, iterations)
    runs = {id(r): r for r in results}  # a shared run is scored once
    scored_src = None if scored is None else np.ascontiguousarray(src64[np.asarray(scored, dtype=np.int64)])
    fit_of = None if scored_src is None else (lambda pose: inlier_fraction(tree, scored_src, pose, min_distance))
    run_scores = {key: run_score(r, penalty, fit_of) for key, r in runs.items()}
    score = [run_scores[id(r)] for r in results]
    best = max(range(len(results)), key=lambda i: (score[i], -i))
    others = [i for i in (range(len(results)) if witnesses is None else witnesses) if i != best]
    agree = bool(others) and all(_same_pose(results[i].pose, results[best].pose, min_distance, AGREE_DEG)
                                 for i in others)
    rivals = [score[i] for i in range(len(results)) if np.isfinite(score[i])
              and not _same_pose(results[i].pose, results[best].pose, RIVAL_GATES * min_distance, RIVAL_DEG)]
    margin = score[best] - max(rivals) if rivals else float("inf")
    ties = _near_ties(results, score, best, tie_band, min_distance) if 0 < tie_band and margin <= tie_band else ()
    return best, replace(results[best], seeds_agree=agree, rival_margin=float(margin), near_ties=ties)


def _near_ties(results: list[RefineResult], score: list[float], best: int, band: float,
               min_distance: float) -> tuple[tuple[int, RefineResult], ...]:
    """:func:`polish_best`'s near ties of run ``best``: (index, result with ``rival_margin`` = its score less the best
    score) of the runs scoring within ``band`` of it, best first, each at a rival pose of every pose taken before."""
    taken, ties = [best], []
    for i in sorted((i for i in range(len(results)) if np.isfinite(score[i])), key=lambda i: (-score[i], i)):
        if len(ties) == MAX_NEAR_TIES or score[i] < score[best] - band:
            break
        if not any(_same_pose(results[i].pose, results[j].pose, RIVAL_GATES * min_distance, RIVAL_DEG) for j in taken):
            taken.append(i)
            ties.append((i, replace(results[i], rival_margin=float(score[i] - score[best]))))
    return tuple(ties)


def _same_pose(a: np.ndarray, b: np.ndarray, translation: float, degrees: float = SAME_SEED_DEG) -> bool:
    """(4, 4) rigid poses within ``degrees`` of rotation and ``translation`` of each other: the angle of
    ``R_a^T R_b`` (its trace is the sum of ``R_a * R_b``) and the length of ``t_b - t_a`` (that of ``a^-1 b``'s
    translation, ``R_a^T (t_b - t_a)``). False when either pose is not finite."""
    cos = (np.sum(a[:3, :3] * b[:3, :3]) - 1.0) / 2.0
    return bool(cos > np.cos(np.radians(degrees)) and np.linalg.norm(b[:3, 3] - a[:3, 3]) < translation)


def _icp_runs(src64: np.ndarray, tgt64: np.ndarray, tree: TargetIndex, normals: np.ndarray, inits: Sequence[np.ndarray],
              max_distance: float, min_distance: float, iterations: int) -> list[RefineResult]:
    """One robust point-to-plane ICP run (module docstring) per (4, 4) seed, in lockstep on a prebuilt target
    index (each gate's steps of all runs share one nearest-neighbour query, :func:`_icp_steps`). A seed within
    ``SAME_SEED_DEG`` and a tenth of ``min_distance`` of an earlier one is not run, and a run that comes within
    ``AGREE_DEG`` and ``min_distance`` of an earlier one after any step (it has converged to that run's pose)
    stops: both take the earlier run's result."""
    gates = np.geomspace(max_distance, min_distance, max(1, iterations))
    poses = [init.copy() for init in inits]
    owner = list(range(len(inits)))  # the run whose result each seed takes
    stalled = [False] * len(inits)  # too few matches to take another step
    wide_src = np.ascontiguousarray(src64[::WIDE_GATE_STRIDE])  # the source of the steps at wide gates
    for gate in [None, *gates]:  # None: the seeds themselves, before any step
        tolerance = (0.1 * min_distance, SAME_SEED_DEG) if gate is None else (min_distance, AGREE_DEG)
        stepping = [j for j in range(len(poses)) if owner[j] == j and not stalled[j]] if gate is not None else []
        if stepping:
            updates = _icp_steps(wide_src if gate > WIDE_GATES * min_distance else src64, tgt64, tree, normals,
                                 [poses[j] for j in stepping], gate)
            for j, update in zip(stepping, updates):
                stalled[j] = update is None
                poses[j] = poses[j] if update is None else update @ poses[j]
        for j in range(len(poses)):
            if owner[j] == j:
                owner[j] = next((i for i in range(j) if owner[i] == i and _same_pose(poses[i], poses[j], *tolerance)),
                                j)
    runs = {j: _evidence_of(tree, normals, src64, inits[j], poses[j], min_distance)
            for j in range(len(poses)) if owner[j] == j}
    for j in range(len(poses)):  # a run that stopped for one that stopped later takes the latter's result
        while owner[owner[j]] != owner[j]:
            owner[j] = owner[owner[j]]
    return [runs[owner[j]] for j in range(len(poses))]


def _icp_steps(src64: np.ndarray, tgt64: np.ndarray, tree: TargetIndex, normals: np.ndarray,
               poses: Sequence[np.ndarray], gate: float) -> list[Optional[np.ndarray]]:
    """(4, 4) update of one damped Gauss-Newton step of robust point-to-plane ICP at ``gate`` (module
    docstring) for each (4, 4) pose, to be applied on the left of it; None for a pose with fewer than 6 matches.
    The (N, 3) source points moved by every pose are paired with the target in one query; each pose's
    normal equations are then formed and solved as if alone."""
    n_src = len(src64)
    moved = np.concatenate([src64 @ pose[:3, :3].T + pose[:3, 3] for pose in poses])
    dist, idx = tree.query(moved, k=1, distance_upper_bound=gate)
    found = np.flatnonzero(np.isfinite(dist))
    bounds = np.searchsorted(found, np.arange(len(poses) + 1) * n_src)  # rows of each pose's matches
    p, nearest = moved[found], idx[found]
    n = normals[nearest]
    residual = np.einsum("ij,ij->i", n, p - tgt64[nearest])
    kernel = gate / 3.0
    weight = kernel ** 2 / (kernel + residual ** 2) ** 2
    jac = np.empty((len(found), 6))  # d r / d (omega, t) = (p x n, n)
    jac[:, 0] = p[:, 1] * n[:, 2] - p[:, 2] * n[:, 1]
    jac[:, 1] = p[:, 2] * n[:, 0] - p[:, 0] * n[:, 2]
    jac[:, 2] = p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]
    jac[:, 3:] = n
    weighted = jac * weight[:, None]
    solvable = [k for k in range(len(poses)) if bounds[k + 1] - bounds[k] >= 6]
    updates: list[Optional[np.ndarray]] = [None] * len(poses)
    if not solvable:
        return updates
    rows = [slice(bounds[k], bounds[k + 1]) for k in solvable]
    hessians = np.stack([weighted[r].T @ jac[r] for r in rows])
    gradients = np.stack([weighted[r].T @ residual[r] for r in rows])
    damping = _DAMPING * np.trace(hessians, axis1=1, axis2=2)[:, None, None] * np.eye(6)
    steps = np.linalg.solve(hessians + damping, -gradients[..., None])[..., 0]
    rotations = Rotation.from_rotvec(steps[:, :3]).as_matrix()
    for k, step, rotation in zip(solvable, steps, rotations):
        update = np.eye(4)
        update[:3, :3] = rotation
        update[:3, 3] = step[3:]
        updates[k] = update
    return updates


def _evidence_of(tree: TargetIndex, normals: np.ndarray, src64: np.ndarray, init: np.ndarray, pose: np.ndarray,
                 min_distance: float) -> RefineResult:
    """The :class:`RefineResult` of a run from ``init`` that ended at ``pose``: ``pose`` when it explains more
    of the source than ``init``, else ``init``."""
    before = _pose_evidence(tree, normals, src64, init, min_distance)
    after = _pose_evidence(tree, normals, src64, pose, min_distance) if np.isfinite(pose).all() else (0.0, 1.0, 0.0)
    accepted = bool(after[0] > before[0])
    kept = after if accepted else before
    return RefineResult(pose=pose if accepted else init.copy(), accepted=accepted, fitness_before=before[0],
                        fitness_after=after[0], inlier_rms_ratio=kept[1], translation_conditioning=kept[2])
