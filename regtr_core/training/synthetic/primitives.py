"""Low-poly triangle primitives (numpy) and a builder that concatenates them into one mesh.

All coordinates are metres in the scene (world) frame, z up. Every primitive returns
``(vertices (V, 3) float64, triangles (T, 3) int64)`` with triangle indices local to the primitive;
:class:`MeshBuilder` offsets and stacks them. Meshes are kept tiny (a box is 12 triangles) because
ray-casting cost grows with scene complexity and scenes are rebuilt for every training seed.
"""
from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]

_BOX_CORNERS = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
    dtype=np.float64,
) / 2.0
_BOX_TRIANGLES = np.array(
    [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
    dtype=np.int64,
)


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw`` radians."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box(center: np.ndarray, size: np.ndarray, yaw: float = 0.0) -> Mesh:
    """Box of extents ``size`` (sx, sy, sz) centred at ``center``, rotated by ``yaw`` about z."""
    verts = (_BOX_CORNERS * np.asarray(size, dtype=np.float64)) @ rot_z(yaw).T + np.asarray(center, dtype=np.float64)
    return verts, _BOX_TRIANGLES.copy()


def box_between(lo: np.ndarray, hi: np.ndarray) -> Mesh:
    """Axis-aligned box spanning corners ``lo`` and ``hi`` (each (3,))."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return box((lo + hi) / 2.0, hi - lo)


def cylinder(base: np.ndarray, radius: float, height: float, segments: int = 10) -> Mesh:
    """Closed vertical prism with ``segments`` sides; ``base`` is the centre of the bottom cap."""
    ang = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(segments)], axis=1)
    base = np.asarray(base, dtype=np.float64)
    top = np.array([0.0, 0.0, height])
    verts = np.concatenate([ring + base, ring + base + top, [base, base + top]], axis=0)
    i = np.arange(segments)
    j = (i + 1) % segments
    bottom_c, top_c = 2 * segments, 2 * segments + 1
    side = np.concatenate([np.stack([i, j, j + segments], 1), np.stack([i, j + segments, i + segments], 1)])
    caps = np.concatenate([np.stack([np.full(segments, bottom_c), j, i], 1),
                           np.stack([np.full(segments, top_c), i + segments, j + segments], 1)])
    return verts, np.concatenate([side, caps]).astype(np.int64)


def sphere(center: np.ndarray, radius: float, rng: np.random.Generator | None = None, bumpiness: float = 0.0,
           n_lat: int = 6, n_lon: int = 10, squash: float = 1.0) -> Mesh:
    """UV sphere (``n_lat`` latitude bands, ``n_lon`` meridians), z-scaled by ``squash``.

    With ``rng`` and ``bumpiness`` > 0 every vertex radius is scaled by U(1-b, 1+b) (foliage look).
    """
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    body = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], axis=-1).reshape(-1, 3)
    unit = np.concatenate([[[0.0, 0.0, 1.0]], body, [[0.0, 0.0, -1.0]]], axis=0)
    scale = np.full(unit.shape[0], float(radius))
    if rng is not None and bumpiness > 0.0:
        scale *= rng.uniform(1.0 - bumpiness, 1.0 + bumpiness, size=unit.shape[0])
    verts = unit * scale[:, None] * np.array([1.0, 1.0, squash]) + np.asarray(center, dtype=np.float64)
    n_rings = n_lat - 1
    k = np.arange(n_lon)
    k1 = (k + 1) % n_lon
    north, south = 0, unit.shape[0] - 1
    tris = [np.stack([np.full(n_lon, north), 1 + k, 1 + k1], 1)]
    for r in range(n_rings - 1):
        a, a1 = 1 + r * n_lon + k, 1 + r * n_lon + k1
        b, b1 = a + n_lon, a1 + n_lon
        tris += [np.stack([a, b, b1], 1), np.stack([a, b1, a1], 1)]
    last = 1 + (n_rings - 1) * n_lon
    tris.append(np.stack([np.full(n_lon, south), last + k1, last + k], 1))
    return verts, np.concatenate(tris).astype(np.int64)


def heightfield(xs: np.ndarray, ys: np.ndarray, z: np.ndarray) -> Mesh:
    """Terrain over the grid ``xs`` (nx,) x ``ys`` (ny,) with heights ``z`` (nx, ny)."""
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    verts = np.stack([gx, gy, z], axis=-1).reshape(-1, 3)
    nx, ny = len(xs), len(ys)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, tris.astype(np.int64)


class MeshBuilder:
    """Accumulates primitives; :meth:`build` returns one (V, 3) float32 / (T, 3) uint32 mesh."""

    def __init__(self) -> None:
        self._verts: list[np.ndarray] = []
        self._tris: list[np.ndarray] = []
        self._count = 0

    def add(self, mesh: Mesh) -> None:
        """Append a primitive ``(vertices, triangles)``."""
        verts, tris = mesh
        self._verts.append(verts)
        self._tris.append(tris + self._count)
        self._count += verts.shape[0]

    def build(self) -> tuple[np.ndarray, np.ndarray]:
        """All primitives stacked: vertices (V, 3) float32, triangles (T, 3) uint32."""
        if not self._verts:
            raise ValueError("empty mesh: no primitive was added")
        return (np.concatenate(self._verts).astype(np.float32),
                np.concatenate(self._tris).astype(np.uint32))
