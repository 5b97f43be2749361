"""Procedural indoor rooms and outdoor streets as one low-poly triangle mesh each.

World frame: metres, z up. An indoor room spans x in [-lx/2, lx/2], y in [-ly/2, ly/2], floor at
z = 0. A street runs along x (drivable for |x| <= length/2), road centred on y = 0, ground height
:func:`ground_height`. A :class:`Scene` keeps its open3d ``RaycastingScene`` so that many sensor
poses can be cast against one build (building costs ~1 ms, a pair needs two casts).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import open3d as o3d

from regtr_core.training.synthetic.primitives import Mesh, MeshBuilder, box, box_between, cylinder, heightfield, rot_z, sphere

__all__ = ["Scene", "make_indoor_scene", "make_outdoor_scene", "make_scene", "ground_height", "SCENE_KINDS"]


@dataclass
class Scene:
    """A triangle mesh (world frame) plus generator metadata and a cached ray caster.

    ``vertices`` (V, 3) float32, ``triangles`` (T, 3) uint32, ``meta``: kind-specific layout
    (room size and obstacle footprints; street geometry and ground parameters).
    """

    kind: str
    vertices: np.ndarray
    triangles: np.ndarray
    meta: dict[str, Any]
    _caster: o3d.t.geometry.RaycastingScene | None = field(default=None, repr=False, compare=False)

    def mesh(self) -> o3d.t.geometry.TriangleMesh:
        """The scene as an open3d tensor ``TriangleMesh`` (world frame)."""
        out = o3d.t.geometry.TriangleMesh()
        out.vertex.positions = o3d.core.Tensor(self.vertices)
        out.triangle.indices = o3d.core.Tensor(self.triangles)
        return out

    def caster(self) -> o3d.t.geometry.RaycastingScene:
        """The (lazily built, cached) ``RaycastingScene`` holding this mesh."""
        if self._caster is None:
            self._caster = o3d.t.geometry.RaycastingScene()
            self._caster.add_triangles(o3d.core.Tensor(self.vertices), o3d.core.Tensor(self.triangles))
        return self._caster

    def cast(self, origins: np.ndarray, directions: np.ndarray, nthreads: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays; ``origins`` (N, 3) or (3,), ``directions`` (N, 3) world frame.

        Returns ``t_hit`` (N,) float32 (inf on a miss; distance in units of ``|direction|``) and the
        unit normals (N, 3) float32 of the hit triangles (world frame).
        """
        directions = np.asarray(directions, dtype=np.float32)
        rays = np.empty((directions.shape[0], 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        ans = self.caster().cast_rays(o3d.core.Tensor(rays), nthreads=nthreads)
        return ans["t_hit"].numpy(), ans["primitive_normals"].numpy()


# --------------------------------------------------------------------------------------- indoor

def _yaw_offsets(yaw: float, offsets: np.ndarray) -> np.ndarray:
    """(K, 2) local x/y offsets rotated by ``yaw``."""
    return np.asarray(offsets, dtype=np.float64) @ rot_z(yaw)[:2, :2].T


def _table(rng: np.random.Generator, xy: np.ndarray, yaw: float) -> tuple[list[Mesh], float]:
    w, d, h = rng.uniform(0.6, 2.0), rng.uniform(0.5, 1.0), rng.choice([rng.uniform(0.4, 0.5), rng.uniform(0.7, 0.8)])
    top = 0.04
    parts = [box([*xy, h - top / 2], [w, d, top], yaw)]
    legs = _yaw_offsets(yaw, np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [w / 2 - 0.06, d / 2 - 0.06])
    parts += [box([*(xy + o), (h - top) / 2], [0.05, 0.05, h - top], yaw) for o in legs]
    if rng.random() < 0.5:  # clutter on the table top
        for _ in range(rng.integers(1, 4)):
            s = rng.uniform(0.08, 0.35, size=3)
            off = _yaw_offsets(yaw, [[rng.uniform(-0.4, 0.4) * w, rng.uniform(-0.4, 0.4) * d]])[0]
            parts.append(box([*(xy + off), h + s[2] / 2], s, yaw + rng.uniform(-0.5, 0.5)))
    return parts, float(np.hypot(w, d) / 2)


def _chair(rng: np.random.Generator, xy: np.ndarray, yaw: float) -> tuple[list[Mesh], float]:
    s, seat_h, back_h = rng.uniform(0.4, 0.55), rng.uniform(0.42, 0.5), rng.uniform(0.35, 0.6)
    parts = [box([*xy, seat_h], [s, s, 0.05], yaw)]
    back = _yaw_offsets(yaw, [[-s / 2 + 0.025, 0.0]])[0]
    parts.append(box([*(xy + back), seat_h + back_h / 2], [0.05, s, back_h], yaw))
    legs = _yaw_offsets(yaw, np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (s / 2 - 0.03))
    parts += [box([*(xy + o), seat_h / 2], [0.04, 0.04, seat_h], yaw) for o in legs]
    return parts, float(s * 0.75)


def _against_wall(anchor: np.ndarray, yaw: float, depth: float) -> np.ndarray:
    """Centre of an item of ``depth`` whose back touches the wall at ``anchor``, facing ``yaw``."""
    return anchor + np.array([np.cos(yaw), np.sin(yaw)]) * (depth / 2 + 0.02)


def _cabinet(rng: np.random.Generator, anchor: np.ndarray, yaw: float) -> tuple[list[Mesh], np.ndarray, float]:
    w, d, h = rng.uniform(0.4, 2.0), rng.uniform(0.35, 0.6), rng.uniform(0.7, 2.2)
    xy = _against_wall(anchor, yaw, d)
    return [box([*xy, h / 2], [d, w, h], yaw)], xy, float(np.hypot(w, d) / 2)


def _shelf(rng: np.random.Generator, anchor: np.ndarray, yaw: float) -> tuple[list[Mesh], np.ndarray, float]:
    w, d, h = rng.uniform(0.6, 1.8), rng.uniform(0.3, 0.45), rng.uniform(1.0, 2.2)
    xy = _against_wall(anchor, yaw, d)
    n_boards = int(rng.integers(3, 6))
    parts = [box([*xy, z], [d, w, 0.03], yaw) for z in np.linspace(0.05, h - 0.02, n_boards)]
    sides = _yaw_offsets(yaw, [[0.0, w / 2], [0.0, -w / 2]])
    parts += [box([*(xy + o), h / 2], [d, 0.03, h], yaw) for o in sides]
    parts.append(box([*(xy + _yaw_offsets(yaw, [[-d / 2, 0.0]])[0]), h / 2], [0.02, w, h], yaw))
    return parts, xy, float(np.hypot(w, d) / 2)


def _bed_or_sofa(rng: np.random.Generator, anchor: np.ndarray, yaw: float) -> tuple[list[Mesh], np.ndarray, float]:
    w, d, h = rng.uniform(1.4, 2.2), rng.uniform(0.8, 1.8), rng.uniform(0.35, 0.6)
    xy = _against_wall(anchor, yaw, d)
    back_h = rng.uniform(0.3, 0.6)
    parts = [box([*xy, h / 2], [d, w, h], yaw)]
    back = _yaw_offsets(yaw, [[-d / 2 + 0.1, 0.0]])[0]
    parts.append(box([*(xy + back), h + back_h / 2], [0.2, w, back_h], yaw))
    return parts, xy, float(np.hypot(w, d) / 2)


def _round_item(rng: np.random.Generator, xy: np.ndarray, yaw: float) -> tuple[list[Mesh], float]:
    r, h = rng.uniform(0.1, 0.35), rng.uniform(0.3, 1.8)
    parts = [cylinder([*xy, 0.0], r, h, segments=int(rng.integers(8, 14)))]
    if rng.random() < 0.4:  # potted plant / lamp shade
        parts.append(sphere([*xy, h + r], r * rng.uniform(1.2, 2.0), rng, bumpiness=0.25))
    return parts, float(r * 1.5)


def _crate(rng: np.random.Generator, xy: np.ndarray, yaw: float) -> tuple[list[Mesh], float]:
    s = rng.uniform(0.2, 0.9, size=3)
    return [box([*xy, s[2] / 2], s, yaw)], float(np.hypot(s[0], s[1]) / 2)


_FREE_ITEMS: tuple[Callable[..., tuple[list[Mesh], float]], ...] = (_table, _chair, _round_item, _crate, _table)
_WALL_ITEMS: tuple[Callable[..., tuple[list[Mesh], np.ndarray, float]], ...] = (_cabinet, _shelf, _bed_or_sofa)


def _wall(b: MeshBuilder, rng: np.random.Generator, start: np.ndarray, direction: np.ndarray, length: float,
          height: float, thickness: float, max_openings: int) -> None:
    """Wall from ``start`` along unit ``direction`` (outward side = direction rotated -90 deg).

    Up to ``max_openings`` doors (floor to ~2.05 m) and windows (sill ~0.9 m) are cut out.
    """
    normal = np.array([direction[1], -direction[0]])
    yaw = float(np.arctan2(direction[1], direction[0]))
    openings: list[tuple[float, float, float, float]] = []  # (u0, u1, z0, z1)
    for _ in range(int(rng.integers(0, max_openings + 1))):
        door = rng.random() < 0.45
        width = rng.uniform(0.8, 1.0) if door else rng.uniform(0.6, min(2.5, length / 2))
        u0 = rng.uniform(0.3, max(0.31, length - width - 0.3))
        if u0 + width > length - 0.3 or any(u0 < o[1] + 0.3 and u0 + width + 0.3 > o[0] for o in openings):
            continue
        z0, z1 = (0.0, rng.uniform(2.0, 2.1)) if door else (rng.uniform(0.7, 1.0), rng.uniform(1.9, 2.2))
        openings.append((u0, u0 + width, z0, min(z1, height - 0.1)))
    openings.sort()

    def piece(u0: float, u1: float, z0: float, z1: float) -> None:
        if u1 - u0 > 1e-3 and z1 - z0 > 1e-3:
            c = start + direction * (u0 + u1) / 2 + normal * thickness / 2
            b.add(box([c[0], c[1], (z0 + z1) / 2], [u1 - u0, thickness, z1 - z0], yaw))

    u = 0.0
    for u0, u1, z0, z1 in openings:
        piece(u, u0, 0.0, height)
        piece(u0, u1, 0.0, z0)
        piece(u0, u1, z1, height)
        u = u1
    piece(u, length, 0.0, height)


def _rectangle_walls(b: MeshBuilder, rng: np.random.Generator, lx: float, ly: float, height: float,
                     thickness: float, max_openings: int) -> None:
    """Four walls enclosing [-lx/2, lx/2] x [-ly/2, ly/2] from the outside."""
    hx, hy, t = lx / 2, ly / 2, thickness
    for start, direction, length in (
        ((-hx - t, -hy), (1.0, 0.0), lx + 2 * t), ((hx + t, hy), (-1.0, 0.0), lx + 2 * t),
        ((hx, -hy), (0.0, 1.0), ly), ((-hx, hy), (0.0, -1.0), ly),
    ):
        _wall(b, rng, np.array(start), np.array(direction), length, height, t, max_openings)


def make_indoor_scene(rng: np.random.Generator) -> Scene:
    """A room 3-10 m a side, 2.4-3.4 m high, walls with doors/windows, 2-16 furniture items.

    Half of the rooms sit inside a larger shell (corridor / neighbouring space) visible through
    the openings. ``meta``: ``size`` (lx, ly, h) and ``obstacles`` (K, 3) float64 footprint circles
    ``(x, y, radius)`` that sensor poses must avoid.
    """
    lx, ly = rng.uniform(3.0, 10.0, size=2)
    height = rng.uniform(2.4, 3.4)
    t = rng.uniform(0.1, 0.25)
    b = MeshBuilder()
    b.add(box_between([-lx / 2 - t, -ly / 2 - t, -0.1], [lx / 2 + t, ly / 2 + t, 0.0]))
    b.add(box_between([-lx / 2 - t, -ly / 2 - t, height], [lx / 2 + t, ly / 2 + t, height + 0.1]))
    _rectangle_walls(b, rng, lx, ly, height, t, max_openings=2)
    if rng.random() < 0.5:
        gap = rng.uniform(1.5, 4.0)
        ox, oy = lx + 2 * (t + gap), ly + 2 * (t + gap)
        b.add(box_between([-ox / 2, -oy / 2, -0.2], [ox / 2, oy / 2, -0.1]))
        b.add(box_between([-ox / 2, -oy / 2, height + 0.1], [ox / 2, oy / 2, height + 0.2]))
        _rectangle_walls(b, rng, ox, oy, height + 0.2, 0.2, max_openings=0)

    obstacles: list[tuple[float, float, float]] = []
    for _ in range(int(rng.integers(0, 3))):  # pillars
        s = rng.uniform(0.25, 0.6)
        xy = rng.uniform([-lx / 2 + s, -ly / 2 + s], [lx / 2 - s, ly / 2 - s])
        b.add(box([*xy, height / 2], [s, s, height]))
        obstacles.append((xy[0], xy[1], s * 0.71))
    n_items = int(np.clip(round(lx * ly / rng.uniform(2.5, 5.0)), 2, 16))
    for _ in range(n_items):
        if rng.random() < 0.4:  # against a wall, facing the room
            side = int(rng.integers(4))
            yaw = side * np.pi / 2
            inward = np.array([np.cos(yaw), np.sin(yaw)])
            half_depth = np.array([lx, ly, lx, ly])[side] / 2
            along = np.array([ly, lx, ly, lx])[side] / 2
            anchor = -inward * half_depth + np.array([-inward[1], inward[0]]) * rng.uniform(-0.8, 0.8) * along
            parts, xy, radius = _WALL_ITEMS[int(rng.integers(len(_WALL_ITEMS)))](rng, anchor, yaw)
        else:
            yaw = float(rng.integers(4) * np.pi / 2 if rng.random() < 0.5 else rng.uniform(0, 2 * np.pi))
            xy = rng.uniform([-lx / 2 + 0.4, -ly / 2 + 0.4], [lx / 2 - 0.4, ly / 2 - 0.4])
            parts, radius = _FREE_ITEMS[int(rng.integers(len(_FREE_ITEMS)))](rng, xy, yaw)
        for part in parts:
            b.add(part)
        obstacles.append((xy[0], xy[1], radius))
    verts, tris = b.build()
    meta = {"size": (float(lx), float(ly), float(height)), "obstacles": np.array(obstacles, dtype=np.float64)}
    return Scene("indoor", verts, tris, meta)


# -------------------------------------------------------------------------------------- outdoor

def ground_height(meta: dict[str, Any], x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Street ground height (metres) at world ``x``, ``y`` (same shapes): slope + waves + curbs."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    g = meta["ground"]
    z = g["slope"][0] * x + g["slope"][1] * y
    for (kx, ky), amp, phase in zip(g["wave_k"], g["wave_amp"], g["wave_phase"]):
        z = z + amp * np.sin(kx * x + ky * y + phase)
    return z + meta["curb_height"] * (np.abs(y) >= meta["road_width"] / 2)


def _car(rng: np.random.Generator, x: float, y: float, z: float, yaw: float) -> list[Mesh]:
    length, width = rng.uniform(3.8, 5.0), rng.uniform(1.7, 2.0)
    body_h, cabin_h = rng.uniform(0.6, 0.8), rng.uniform(0.45, 0.6)
    clearance = rng.uniform(0.15, 0.3)
    cabin_l = length * rng.uniform(0.45, 0.6)
    shift = _yaw_offsets(yaw, [[rng.uniform(-0.15, 0.05) * length, 0.0]])[0]
    return [box([x, y, z + clearance + body_h / 2], [length, width, body_h], yaw),
            box([x + shift[0], y + shift[1], z + clearance + body_h + cabin_h / 2], [cabin_l, width * 0.9, cabin_h],
                yaw)]


def _tree(rng: np.random.Generator, x: float, y: float, z: float) -> list[Mesh]:
    trunk_h, trunk_r = rng.uniform(1.5, 4.0), rng.uniform(0.1, 0.3)
    crown_r = rng.uniform(1.0, 3.0)
    parts = [cylinder([x, y, z - 0.2], trunk_r, trunk_h + 0.2 + crown_r * 0.5, segments=8)]
    parts.append(sphere([x, y, z + trunk_h + crown_r * 0.8], crown_r, rng, bumpiness=0.3, squash=rng.uniform(0.7, 1.3)))
    if rng.random() < 0.4:
        off = rng.normal(size=2) * crown_r * 0.5
        parts.append(sphere([x + off[0], y + off[1], z + trunk_h + crown_r * 1.2], crown_r * 0.7, rng, bumpiness=0.3))
    return parts


def _pole(rng: np.random.Generator, x: float, y: float, z: float, side: float) -> list[Mesh]:
    kind = rng.random()
    if kind < 0.5:  # street light with an arm over the road
        h, r = rng.uniform(5.0, 9.0), rng.uniform(0.08, 0.18)
        arm = rng.uniform(1.0, 2.5)
        return [cylinder([x, y, z - 0.2], r, h + 0.2, segments=8),
                box([x, y - side * arm / 2, z + h], [0.12, arm, 0.1]),
                box([x, y - side * arm, z + h - 0.1], [0.5, 0.25, 0.15])]
    if kind < 0.8:  # traffic sign
        h = rng.uniform(2.2, 3.0)
        return [cylinder([x, y, z - 0.2], 0.04, h + 0.2, segments=6),
                box([x, y, z + h], [0.05, rng.uniform(0.5, 0.9), rng.uniform(0.5, 0.9)])]
    h, r = rng.uniform(6.0, 10.0), rng.uniform(0.12, 0.22)  # utility pole
    return [cylinder([x, y, z - 0.2], r, h + 0.2, segments=8), box([x, y, z + h - 0.5], [0.15, 2.0, 0.12])]


def _building(rng: np.random.Generator, meta: dict[str, Any], x0: float, x1: float, facade_y: float,
              side: float) -> list[Mesh]:
    depth, height = rng.uniform(8.0, 20.0), rng.uniform(4.0, 30.0)
    base = float(ground_height(meta, np.array([x0, x1]), np.array([facade_y, facade_y])).min()) - 1.0
    y_back = facade_y + side * depth
    lo, hi = min(facade_y, y_back), max(facade_y, y_back)
    parts = [box_between([x0, lo, base], [x1, hi, base + 1.0 + height])]
    if rng.random() < 0.3 and x1 - x0 > 2.0:  # set-back upper storeys on the roof
        y_in = facade_y + side * rng.uniform(1.0, 3.0)
        top = base + 1.0 + height
        parts.append(box_between([x0 + 0.5, min(y_in, y_back), top],
                                 [x1 - 0.5, max(y_in, y_back), top + rng.uniform(3.0, 8.0)]))
    if rng.random() < 0.6:  # balconies / bay windows / awnings sticking out of the facade
        n_rows = int(max(1, height // 3.0))
        rows = rng.choice(n_rows, size=min(n_rows, int(rng.integers(1, 4))), replace=False)
        out = rng.uniform(0.6, 1.5)
        for row in rows:
            z = base + 1.0 + 3.0 * row + rng.uniform(2.2, 2.8)
            xa = rng.uniform(x0 + 0.5, max(x0 + 0.6, x1 - 3.0))
            xb = min(x1 - 0.5, xa + rng.uniform(2.0, 6.0))
            y_out = facade_y - side * out
            parts.append(box_between([xa, min(facade_y, y_out), z],
                                     [xb, max(facade_y, y_out), z + rng.uniform(0.15, 1.0)]))
    return parts


def make_outdoor_scene(rng: np.random.Generator) -> Scene:
    """A straight street 80-160 m long: sloped noisy ground with curbs, facades, poles, cars, trees.

    ``meta``: ``length``, ``road_width``, ``sidewalk``, ``curb_height``, ``lane_y`` (ego lane
    centre, keep-right), ``ground`` (parameters of :func:`ground_height`).
    """
    length, road_w = rng.uniform(80.0, 160.0), rng.uniform(6.0, 14.0)
    sidewalk, curb = rng.uniform(1.5, 4.0), rng.uniform(0.1, 0.18)
    n_waves = 3
    meta: dict[str, Any] = {
        "length": float(length), "road_width": float(road_w), "sidewalk": float(sidewalk), "curb_height": float(curb),
        "lane_y": float(-road_w / 4),
        "ground": {"slope": rng.uniform(-0.03, 0.03, size=2), "wave_k": rng.uniform(-0.15, 0.15, size=(n_waves, 2)),
                   "wave_amp": rng.uniform(0.0, 0.15, size=n_waves), "wave_phase": rng.uniform(0, 2 * np.pi, n_waves)},
    }
    b = MeshBuilder()
    x_half = length / 2 + 30.0
    y_half = road_w / 2 + sidewalk + 35.0
    xs = np.arange(-x_half, x_half + 1e-6, 2.0)
    edges = [s * (road_w / 2 + d) for s in (-1.0, 1.0) for d in (-0.03, 0.0)]
    ys = np.unique(np.concatenate([np.arange(-y_half, y_half + 1e-6, 1.5), edges]))
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    z = ground_height(meta, gx, gy) + rng.normal(scale=0.01, size=gx.shape)
    b.add(heightfield(xs, ys, z))

    for side in (-1.0, 1.0):
        setback = rng.uniform(0.0, 3.0)
        facade_y = side * (road_w / 2 + sidewalk + setback)
        x = -x_half + 5.0
        while x < x_half - 5.0:
            width = rng.uniform(6.0, 25.0)
            for part in _building(rng, meta, x, min(x + width, x_half - 5.0), facade_y, side):
                b.add(part)
            x += width + (rng.uniform(2.0, 8.0) if rng.random() < 0.3 else 0.0)
        # poles near the curb, trees on the sidewalk
        pole_y = side * (road_w / 2 + rng.uniform(0.3, 0.7))
        for px in np.arange(-x_half + rng.uniform(0, 20), x_half - 5.0, rng.uniform(12.0, 35.0)):
            for part in _pole(rng, px, pole_y, float(ground_height(meta, px, pole_y)), side):
                b.add(part)
        if rng.random() < 0.7:
            tree_y = side * (road_w / 2 + sidewalk * rng.uniform(0.5, 0.8))
            for tx in np.arange(-x_half + rng.uniform(0, 10), x_half - 5.0, rng.uniform(7.0, 20.0)):
                tx += rng.uniform(-1.5, 1.5)
                for part in _tree(rng, tx, tree_y, float(ground_height(meta, tx, tree_y))):
                    b.add(part)
        # parked cars where they leave the ego lane free (the ego lane is on the -y side)
        parked_ok = side > 0 or road_w > 13.2
        if parked_ok and rng.random() < 0.75:
            cy = side * (road_w / 2 - rng.uniform(1.0, 1.2))
            cx = -x_half + rng.uniform(0.0, 8.0)
            while cx < x_half - 5.0:
                if rng.random() < 0.6:
                    for part in _car(rng, cx, cy, float(ground_height(meta, cx, cy)), rng.normal(scale=0.05)):
                        b.add(part)
                cx += rng.uniform(5.0, 9.0)
        elif side > 0 and road_w > 9.0 and rng.random() < 0.7:  # traffic in the opposite lane
            cy = road_w / 4
            for cx in rng.uniform(-x_half, x_half, size=int(rng.integers(1, 6))):
                for part in _car(rng, cx, cy, float(ground_height(meta, cx, cy)), np.pi + rng.normal(scale=0.03)):
                    b.add(part)
        if rng.random() < 0.5:  # hedges / low walls in front of the facades
            hy = facade_y - side * rng.uniform(0.3, 0.8)
            for hx in rng.uniform(-x_half, x_half, size=int(rng.integers(2, 8))):
                ln, hh = rng.uniform(2.0, 10.0), rng.uniform(0.5, 1.5)
                gz = float(ground_height(meta, hx, hy))
                b.add(box([hx, hy, gz + hh / 2 - 0.1], [ln, rng.uniform(0.3, 0.9), hh + 0.2]))
    verts, tris = b.build()
    return Scene("outdoor", verts, tris, meta)


SCENE_KINDS: dict[str, Callable[[np.random.Generator], Scene]] = {
    "indoor": make_indoor_scene,
    "outdoor": make_outdoor_scene,
}


def make_scene(kind: str, rng: np.random.Generator) -> Scene:
    """Dispatch to the generator of ``kind`` ("indoor" | "outdoor"); ``ValueError`` otherwise."""
    if kind not in SCENE_KINDS:
        raise ValueError(f"unknown scene kind {kind!r}; expected one of {sorted(SCENE_KINDS)}")
    return SCENE_KINDS[kind](rng)
