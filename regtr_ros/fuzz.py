"""Malformed and hostile sensor_msgs/PointCloud2 messages for robustness tests and benchmarks.

Every kind is a message DDS will carry (all fields within their ROS types) but that a careless
converter would crash on, hang on, or turn into garbage: random bytes, short / long data, NaN and
inf coordinates, empty clouds, absurd ``point_step`` / ``row_step`` / ``height x width``, zero-count
and overlapping fields, unknown datatypes, missing x/y/z, big-endian flags, huge coordinates.
Some kinds (long data, big-endian, huge coordinates) still decode to finite points: the node must
treat them like any other cloud.
"""
from __future__ import annotations

import array
from typing import Any, Callable

import numpy as np

UINT32_MAX = 2 ** 32 - 1


def _field(name: str, offset: int, datatype: int = 7, count: int = 1) -> Any:
    from sensor_msgs.msg import PointField

    return PointField(name=name, offset=offset, datatype=datatype, count=count)


def _xyz_fields() -> list:
    return [_field("x", 0), _field("y", 4), _field("z", 8)]


def _cloud(stamp_ns: int, frame: str, fields: list, width: int, height: int, point_step: int,
           row_step: int, data: bytes, bigendian: bool = False) -> Any:
    from sensor_msgs.msg import PointCloud2

    from regtr_ros.messages import header

    msg = PointCloud2(header=header(stamp_ns, frame), fields=fields, width=width, height=height,
                      point_step=point_step, row_step=row_step, is_bigendian=bigendian, is_dense=False)
    msg.data = array.array("B", data)
    return msg


def _packed(xyz: np.ndarray) -> bytes:
    return np.ascontiguousarray(xyz, dtype=np.float32).tobytes()


def _random_bytes(rng, stamp, frame):
    n_fields = int(rng.integers(0, 5))
    names = ["x", "y", "z", "intensity", "", "x"]
    fields = [_field(str(rng.choice(names)), int(rng.integers(0, 64)), int(rng.integers(0, 12)),
                     int(rng.integers(0, 4))) for _ in range(n_fields)]
    width, height = int(rng.integers(0, 300)), int(rng.integers(0, 3))
    step = int(rng.integers(0, 40))
    data = rng.integers(0, 256, int(rng.integers(0, 4096)), dtype=np.uint8).tobytes()
    return _cloud(stamp, frame, fields, width, height, step, int(rng.integers(0, 10000)), data)


def _valid_layout(n: int, data: bytes, **kw):
    def make(rng, stamp, frame):
        args = dict(fields=_xyz_fields(), width=n, height=1, point_step=12, row_step=12 * n, data=data)
        args.update(kw)
        return _cloud(stamp, frame, **args)
    return make


def _short(rng, stamp, frame):
    n = int(rng.integers(20, 500))
    cut = int(rng.integers(1, 12 * n))
    return _valid_layout(n, _packed(rng.normal(size=(n, 3)))[:-cut])(rng, stamp, frame)


def _long(rng, stamp, frame):
    n = int(rng.integers(20, 200))
    return _valid_layout(n, _packed(rng.normal(size=(n + 50, 3))))(rng, stamp, frame)


def _special(value: float) -> Callable:
    def make(rng, stamp, frame):
        n = int(rng.integers(20, 500))
        return _valid_layout(n, _packed(np.full((n, 3), value)))(rng, stamp, frame)
    return make


def _nan_inf_mix(rng, stamp, frame):
    n = int(rng.integers(20, 500))
    xyz = rng.choice(np.array([np.nan, np.inf, -np.inf], dtype=np.float32), size=(n, 3))
    xyz[:3] = rng.normal(size=(3, 3))  # a few finite points: fewer than min_points
    return _valid_layout(n, _packed(xyz))(rng, stamp, frame)


def _empty(rng, stamp, frame):
    return _valid_layout(0, b"")(rng, stamp, frame)


def _huge_point_step(rng, stamp, frame):
    return _valid_layout(4, _packed(rng.normal(size=(4, 3))), point_step=int(rng.integers(2 ** 20, UINT32_MAX)),
                         row_step=UINT32_MAX)(rng, stamp, frame)


def _huge_dims(rng, stamp, frame):
    return _valid_layout(UINT32_MAX, _packed(rng.normal(size=(8, 3))), height=UINT32_MAX,
                         row_step=12)(rng, stamp, frame)


def _bad_row_step(rng, stamp, frame):
    n = 64
    return _valid_layout(n, _packed(rng.normal(size=(n, 3))), height=2,
                         row_step=int(rng.integers(0, 12 * n)))(rng, stamp, frame)


def _zero_count(rng, stamp, frame):
    fields = [_field("x", 0, 7, 0), _field("y", 0, 7, 0), _field("z", 0, 7, 0)]
    return _cloud(stamp, frame, fields, 100, 1, 0, 0, b"")


def _missing_xyz(rng, stamp, frame):
    n = 50
    return _cloud(stamp, frame, [_field("intensity", 0)], n, 1, 4, 4 * n, _packed(rng.normal(size=(n, 1))))


def _bad_datatype(rng, stamp, frame):
    fields = [_field("x", 0, int(rng.choice([0, 9, 13, 255]))), _field("y", 4), _field("z", 8)]
    n = 50
    return _cloud(stamp, frame, fields, n, 1, 12, 12 * n, _packed(rng.normal(size=(n, 3))))


def _field_past_step(rng, stamp, frame):
    fields = [_field("x", 0), _field("y", 4), _field("z", int(rng.integers(9, 1000)))]
    n = 50
    return _cloud(stamp, frame, fields, n, 1, 12, 12 * n, _packed(rng.normal(size=(n, 3))))


def _duplicate_fields(rng, stamp, frame):
    fields = _xyz_fields() + [_field("x", 0)]
    n = 50
    return _cloud(stamp, frame, fields, n, 1, 12, 12 * n, _packed(rng.normal(size=(n, 3))))


def _bigendian(rng, stamp, frame):
    n = 100
    return _valid_layout(n, _packed(rng.normal(size=(n, 3))), bigendian=True)(rng, stamp, frame)


def _huge_coordinates(rng, stamp, frame):
    n = 100
    return _valid_layout(n, _packed(rng.uniform(-3e38, 3e38, size=(n, 3))))(rng, stamp, frame)


def _duplicate_point(rng, stamp, frame):
    n = 100
    return _valid_layout(n, _packed(np.ones((n, 3))))(rng, stamp, frame)


KINDS: dict[str, Callable[[np.random.Generator, int, str], Any]] = {
    "random_bytes": _random_bytes, "short_data": _short, "long_data": _long, "all_nan": _special(np.nan),
    "all_inf": _special(np.inf), "nan_inf_mix": _nan_inf_mix, "empty": _empty,
    "huge_point_step": _huge_point_step, "huge_dims": _huge_dims, "bad_row_step": _bad_row_step,
    "zero_count_fields": _zero_count, "missing_xyz": _missing_xyz, "bad_datatype": _bad_datatype,
    "field_past_step": _field_past_step, "duplicate_fields": _duplicate_fields, "bigendian": _bigendian,
    "huge_coordinates": _huge_coordinates, "duplicate_point": _duplicate_point,
}


def hostile_cloud(rng: np.random.Generator, stamp_ns: int, frame: str = "hostile") -> tuple[str, Any]:
    """(kind, message) of a random kind; ``random_bytes`` is drawn as often as all others together."""
    names = list(KINDS)
    kind = "random_bytes" if rng.random() < 0.5 else str(rng.choice(names))
    return kind, KINDS[kind](rng, stamp_ns, frame)


def publish_hostile(publishers: list, rng: np.random.Generator, count: int, first_stamp_ns: int,
                    spacing_ns: int = 1_000_000_000, pair_every: int = 50,
                    pause: Callable[[], None] = lambda: None, burst: int = 25) -> dict[str, int]:
    """Publish ``count`` hostile clouds alternately on ``publishers`` (source, target).

    Stamps are ``first_stamp_ns + i * spacing_ns`` (target ones shifted by half a spacing) so that
    decodable hostile clouds never pair with each other, except every ``pair_every``-th which goes
    out on both topics with one stamp (a hostile *pair* the node will try to register).
    ``pause()`` runs after every ``burst`` messages (spin the executor there). Returns kind -> count.
    """
    kinds: dict[str, int] = {}
    for i in range(count):
        stamp = first_stamp_ns + i * spacing_ns
        kind, msg = hostile_cloud(rng, stamp)
        if pair_every and i % pair_every == pair_every - 1:
            for pub in publishers:
                pub.publish(msg)
        else:
            index = i % len(publishers)
            msg.header.stamp.nanosec = (stamp + index * spacing_ns // 2) % 1_000_000_000
            msg.header.stamp.sec = (stamp + index * spacing_ns // 2) // 1_000_000_000
            publishers[index].publish(msg)
        kinds[kind] = kinds.get(kind, 0) + 1
        if i % burst == burst - 1:
            pause()
    return kinds
