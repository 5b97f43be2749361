"""msg_tools.pointcloud2: round trips (hypothesis), hand-packed buffers, vendor layouts, every error path."""
from __future__ import annotations

import array
import struct
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from msg_tools import PointCloudFormatError
from msg_tools.bags import from_rclpy
from msg_tools.pointcloud2 import (DATATYPE_CODES, FLOAT32, FLOAT64, INT8, INT16, INT32, UINT8, UINT16, UINT32,
                                   create_cloud, create_cloud_xyz32, dtype_from_fields, point_fields, read_points,
                                   read_points_numpy, read_xyz)

STRUCT_CODES = {INT8: "b", UINT8: "B", INT16: "h", UINT16: "H", INT32: "i", UINT32: "I", FLOAT32: "f", FLOAT64: "d"}


def field(name: str, offset: int, datatype: int, count: int = 1) -> PointField:
    return PointField(name=name, offset=offset, datatype=datatype, count=count)


def cloud_msg(fields, data: bytes, *, width: int, height: int = 1, point_step: int, row_step: int | None = None,
              big: bool = False, dense: bool = False) -> PointCloud2:
    """A real rclpy PointCloud2 with hand-made bytes."""
    msg = PointCloud2(header=Header(frame_id="f"), height=height, width=width, fields=fields,
                      is_bigendian=big, point_step=point_step,
                      row_step=point_step * width if row_step is None else row_step, is_dense=dense)
    msg.data = array.array("B", data)
    return msg


def random_values(rng: np.random.Generator, code: str, shape: tuple) -> np.ndarray:
    dt = np.dtype(code).newbyteorder("=")
    if dt.kind == "f":
        return rng.standard_normal(shape).astype(dt) * 100
    info = np.iinfo(dt)
    return rng.integers(info.min, info.max, size=shape, endpoint=True, dtype=dt)


def expand_names(fields) -> list[str]:
    return [f"{f.name}_{k}" if f.count > 1 else f.name for f in fields for k in range(f.count)]


# ---------------------------------------------------------------- property tests: round trips

layout_strategy = st.lists(
    st.tuples(st.sampled_from(sorted(DATATYPE_CODES)), st.integers(1, 3), st.integers(0, 5)),
    min_size=1, max_size=5)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=layout_strategy, trailing=st.integers(0, 9), height=st.integers(1, 3), width=st.integers(0, 7),
       seed=st.integers(0, 2**32 - 1), big=st.booleans(), row_pad=st.integers(0, 13))
def test_round_trip_all_dtypes_endianness_padding(layout, trailing, height, width, seed, big, row_pad):
    rng = np.random.default_rng(seed)
    fields, offset = [], 0
    for i, (datatype, count, pad) in enumerate(layout):
        offset += pad
        fields.append(field(f"f{i}", offset, datatype, count))
        offset += int(DATATYPE_CODES[datatype][1]) * count
    point_step = offset + trailing
    dtype = dtype_from_fields(fields, point_step)
    points = np.zeros((height, width), dtype=dtype)
    for name in dtype.names:
        points[name] = random_values(rng, dtype[name].str, (height, width))

    # create_cloud -> read_points (native order, point_step padding, organised)
    cloud = create_cloud(Header(frame_id="f"), fields, points if height > 1 else points[0], point_step)
    assert isinstance(cloud, PointCloud2)
    assert (cloud.height, cloud.width, cloud.point_step) == (height if height > 1 else 1, width, point_step)
    back = read_points(cloud, reshape_organized_cloud=True)
    expected = points if height > 1 else points[0]
    assert back.dtype.names == dtype.names
    for name in dtype.names:
        np.testing.assert_array_equal(back[name], expected[name])

    # hand-made bytes in either byte order with row_step padding -> read_points
    order = ">" if big else "<"
    row_step = width * point_step + row_pad
    raw = np.zeros((height, row_step), dtype=np.uint8)
    raw[:, : width * point_step] = points.astype(dtype.newbyteorder(order)).view(np.uint8).reshape(height, -1)
    msg = cloud_msg(fields, raw.tobytes(), width=width, height=height, point_step=point_step,
                    row_step=row_step, big=big)
    flat = read_points(msg)
    assert flat.dtype.isnative or all(flat.dtype[n].isnative for n in flat.dtype.names)
    for name in dtype.names:
        np.testing.assert_array_equal(flat[name], points[name].reshape(-1))
    # same through a rosbags-deserialised copy (duck typing, numpy data)
    dup = from_rclpy(msg)
    for name in dtype.names:
        np.testing.assert_array_equal(read_points(dup)[name], points[name].reshape(-1))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 40), seed=st.integers(0, 2**32 - 1), big=st.booleans(),
       dtype_code=st.sampled_from([FLOAT32, FLOAT64, INT16]))
def test_read_xyz_matches_read_points(n, seed, big, dtype_code):
    rng = np.random.default_rng(seed)
    size = int(DATATYPE_CODES[dtype_code][1])
    fields = [field("z", 0, dtype_code), field("pad", size, UINT8), field("x", size + 4, dtype_code),
              field("y", 2 * size + 4, dtype_code)]
    point_step = 3 * size + 6
    dtype = dtype_from_fields(fields, point_step, ">" if big else "<")
    arr = np.zeros(n, dtype=dtype)
    for name in "xyz":
        arr[name] = random_values(rng, dtype[name].str, (n,))
    msg = cloud_msg(fields, arr.tobytes(), width=n, point_step=point_step, big=big)
    xyz = read_xyz(msg)
    assert xyz.dtype == np.float32 and xyz.shape == (n, 3)
    np.testing.assert_array_equal(xyz, np.stack([arr[a].astype(np.float32) for a in "xyz"], axis=1))


# ---------------------------------------------------------------- hand-packed buffers (struct)

ALL_TYPES = [INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64]
SAMPLE = {INT8: -7, UINT8: 250, INT16: -30000, UINT16: 65000, INT32: -2_000_000_000, UINT32: 4_000_000_000,
          FLOAT32: 1.5, FLOAT64: -2.25e300}


@pytest.mark.parametrize("big", [False, True])
def test_struct_packed_all_types_with_padding(big):
    # every datatype once, a 3-byte gap after the int8s, 5 bytes trailing padding, 7 bytes row padding
    fields, fmt, offset = [], "", 0
    for i, datatype in enumerate(ALL_TYPES):
        if i == 2:
            fmt += "3x"
            offset += 3
        fields.append(field(f"v{datatype}", offset, datatype))
        fmt += STRUCT_CODES[datatype]
        offset += struct.calcsize("<" + STRUCT_CODES[datatype])
    fmt += "5x"
    prefix = ">" if big else "<"
    point_step = struct.calcsize(prefix + fmt)
    width, height = 3, 2
    def value(d: int, r: int, c: int):
        return SAMPLE[d] + r * width + c  # stays in range for every type

    rows = [b"".join(struct.pack(prefix + fmt, *[value(d, r, c) for d in ALL_TYPES]) for c in range(width))
            + b"\xee" * 7 for r in range(height)]
    msg = cloud_msg(fields, b"".join(rows), width=width, height=height, point_step=point_step,
                    row_step=width * point_step + 7, big=big)
    pts = read_points(msg, reshape_organized_cloud=True)
    assert pts.shape == (height, width)
    for d in ALL_TYPES:
        want = np.array([[value(d, r, c) for c in range(width)] for r in range(height)], dtype=np.float64)
        np.testing.assert_allclose(pts[f"v{d}"].astype(np.float64), want, rtol=1e-7)
    assert pts.dtype.itemsize == point_step


def test_count_greater_than_one_and_unnamed_field():
    fields = [field("normal", 0, FLOAT32, 3), field("", 12, UINT8, 2)]
    data = struct.pack("<3f2B2x", 0.1, 0.2, 0.3, 9, 8) + struct.pack("<3f2B2x", 1.0, 2.0, 3.0, 7, 6)
    msg = cloud_msg(fields, data, width=2, point_step=16)
    pts = read_points(msg)
    assert pts.dtype.names == ("normal_0", "normal_1", "normal_2", "unnamed_field_1_0", "unnamed_field_1_1")
    np.testing.assert_allclose(read_points_numpy(msg, ["normal_0", "normal_1", "normal_2"]),
                               [[0.1, 0.2, 0.3], [1, 2, 3]], rtol=1e-6)
    np.testing.assert_array_equal(pts["unnamed_field_1_1"], [8, 6])


# ---------------------------------------------------------------- vendor layouts

def test_velodyne_xyzirt_packed_22():
    fields = [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32),
              field("intensity", 12, FLOAT32), field("ring", 16, UINT16), field("time", 18, FLOAT32)]
    pts = [(1.0, 2.0, 3.0, 10.0, 5, -0.05), (4.0, 5.0, 6.0, 20.0, 15, -0.01)]
    msg = cloud_msg(fields, b"".join(struct.pack("<4fHf", *p) for p in pts), width=2, point_step=22)
    out = read_points(msg, ["ring", "time"])
    np.testing.assert_array_equal(out["ring"], [5, 15])
    np.testing.assert_allclose(out["time"], [-0.05, -0.01], rtol=1e-6)
    np.testing.assert_array_equal(read_xyz(msg), [[1, 2, 3], [4, 5, 6]])


def test_velodyne_pcl_aligned_32():
    fields = [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32),
              field("intensity", 16, FLOAT32), field("ring", 20, UINT16), field("time", 24, FLOAT32)]
    data = b"".join(struct.pack("<3f4xfH2xf4x", i, -i, 2 * i, 100 + i, i % 16, i * 1e-3) for i in range(50))
    msg = cloud_msg(fields, data, width=50, point_step=32)
    out = read_points(msg)
    np.testing.assert_array_equal(out["ring"], np.arange(50) % 16)
    np.testing.assert_array_equal(read_xyz(msg)[:, 1], -np.arange(50, dtype=np.float32))


def test_ouster_point_step_48():
    fields = [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32),
              field("intensity", 16, FLOAT32), field("t", 20, UINT32), field("reflectivity", 24, UINT16),
              field("ring", 26, UINT16), field("ambient", 28, UINT16), field("range", 32, UINT32)]
    width, height = 16, 4  # organised by beam
    data = b"".join(struct.pack("<3f4xfIHHH2xI12x", c * 0.5, r * 1.0, 0.25, 7.0, c * 1000, 3, r, 40, 1234 + c)
                    for r in range(height) for c in range(width))
    msg = cloud_msg(fields, data, width=width, height=height, point_step=48, dense=True)
    pts = read_points(msg, reshape_organized_cloud=True)
    assert pts.shape == (height, width)
    np.testing.assert_array_equal(pts["ring"][:, 0], np.arange(height))
    np.testing.assert_array_equal(pts["t"][0], np.arange(width) * 1000)
    np.testing.assert_array_equal(pts["range"][2], 1234 + np.arange(width))
    assert read_xyz(msg).shape == (height * width, 3)


@pytest.mark.parametrize("point_step,rgb_offset", [(16, 12), (32, 16)])
def test_organised_depth_camera_with_nans_and_row_padding(point_step, rgb_offset):
    height, width, row_pad = 6, 8, 24
    fields = [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32),
              field("rgb", rgb_offset, FLOAT32)]
    dtype = dtype_from_fields(fields, point_step)
    grid = np.zeros((height, width), dtype=dtype)
    v, u = np.mgrid[0:height, 0:width]
    grid["z"] = 1.0 + v
    grid["x"], grid["y"] = u * 0.1, v * 0.1
    grid["rgb"] = np.array([0x00FF8040], dtype=np.uint32).view(np.float32)[0]
    holes = (u + v) % 5 == 0
    for a in "xyz":
        grid[a][holes] = np.nan
    raw = np.full((height, width * point_step + row_pad), 0xAB, dtype=np.uint8)
    raw[:, : width * point_step] = grid.view(np.uint8).reshape(height, -1)
    for dense_claim in (False, True):  # is_dense=True is a lie here: NaNs must still be dropped
        msg = cloud_msg(fields, raw.tobytes(), width=width, height=height, point_step=point_step,
                        row_step=width * point_step + row_pad, dense=dense_claim)
        xyz = read_xyz(msg)
        assert xyz.shape == (int((~holes).sum()), 3)
        assert np.isfinite(xyz).all()
        assert read_xyz(msg, skip_nans=False).shape == (height * width, 3)
        organised = read_points(msg, reshape_organized_cloud=True)
        assert organised.shape == (height, width)
        np.testing.assert_array_equal(organised["z"][~holes], grid["z"][~holes])
        assert np.isnan(organised["z"][holes]).all()
        assert read_points(msg, skip_nans=True).shape == (int((~holes).sum()),)
        rgb = read_points(msg, ["rgb"])["rgb"].view(np.uint32)
        assert (rgb == 0x00FF8040).all()


# ---------------------------------------------------------------- API semantics

def test_create_cloud_variants_and_selection():
    header = Header(frame_id="lidar")
    xyz = np.arange(12, dtype=np.float32).reshape(4, 3)
    cloud = create_cloud_xyz32(header, xyz)
    assert isinstance(cloud, PointCloud2) and cloud.header.frame_id == "lidar"
    assert [f.name for f in cloud.fields] == ["x", "y", "z"] and cloud.point_step == 12 and cloud.row_step == 48
    assert cloud.is_bigendian == (sys.byteorder != "little") and cloud.is_dense is False
    np.testing.assert_array_equal(read_points_numpy(cloud), xyz)
    np.testing.assert_array_equal(read_xyz(cloud), xyz)
    # Python lists and structured input give the same bytes
    assert bytes(create_cloud_xyz32(header, xyz.tolist()).data) == bytes(cloud.data)
    assert bytes(create_cloud(header, cloud.fields, read_points(cloud)).data) == bytes(cloud.data)
    # uvs (flat indices, after skip_nans) and field selection
    np.testing.assert_array_equal(read_points_numpy(cloud, ["z", "x"], uvs=[3, 0]), [[11, 9], [2, 0]])
    # mixed types: padded field cast from float input
    fields, step = point_fields([("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("ring", UINT16)], 16)
    mixed = create_cloud(header, fields, np.array([[1, 2, 3, 7], [4, 5, 6, 9]], dtype=np.float64), step)
    pts = read_points(mixed)
    np.testing.assert_array_equal(pts["ring"], [7, 9])
    assert pts.dtype["ring"] == np.uint16
    assert bytes(mixed.data)[14:16] == b"\x00\x00"  # trailing padding is zeroed (deterministic bytes)
    with pytest.raises(PointCloudFormatError, match="same|different"):
        read_points_numpy(mixed)
    empty = create_cloud_xyz32(header, np.zeros((0, 3), np.float32))
    assert empty.width == 0 and read_xyz(empty).shape == (0, 3) and read_points(empty).shape == (0,)


def test_big_endian_input_is_not_modified():
    fields = [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32)]
    data = struct.pack(">3f", 1.0, 2.0, 3.0)
    msg = cloud_msg(fields, data, width=1, point_step=12, big=True)
    np.testing.assert_array_equal(read_points_numpy(msg), [[1, 2, 3]])
    assert bytes(msg.data) == data


# ---------------------------------------------------------------- error paths

def ns_cloud(**overrides):
    base = dict(height=1, width=2, point_step=12, row_step=24, is_bigendian=False, is_dense=False,
                fields=[SimpleNamespace(name=a, offset=4 * i, datatype=FLOAT32, count=1) for i, a in enumerate("xyz")],
                data=bytes(24))
    base.update(overrides)
    return SimpleNamespace(**base)


@pytest.mark.parametrize("overrides,match", [
    (dict(data=bytes(23)), "shorter than row_step"),
    (dict(point_step=0, row_step=0), "point_step is 0"),
    (dict(row_step=20), "row_step 20 is smaller"),
    (dict(fields=[SimpleNamespace(name="x", offset=10, datatype=FLOAT32, count=1)]), "beyond point_step"),
    (dict(fields=[SimpleNamespace(name="x", offset=0, datatype=9, count=1)]), "unknown datatype 9"),
    (dict(fields=[SimpleNamespace(name="x", offset=0, datatype=0, count=1)]), "unknown datatype 0"),
    (dict(fields=[SimpleNamespace(name="x", offset=0, datatype=FLOAT32, count=0)]), "count 0"),
    (dict(fields=[SimpleNamespace(name="x", offset=0, datatype=FLOAT32, count=4)]), "beyond point_step"),
    (dict(fields=[SimpleNamespace(name="x", offset=0, datatype=FLOAT32, count=1)] * 2), "duplicate"),
    (dict(fields=[]), "no fields"),
    (dict(width=2**31, height=2**31, row_step=12 * 2**31), "more than 4 GiB"),
    (dict(width=2**20, row_step=12 * 2**20), "shorter than row_step"),
    (dict(data="not bytes"), "not bytes"),
    (dict(data=[1, 2, 300]), "not a byte sequence"),
    (dict(width=-1), "negative"),
])
def test_format_errors(overrides, match):
    with pytest.raises(PointCloudFormatError, match=match):
        read_points(ns_cloud(**overrides))
    with pytest.raises(PointCloudFormatError, match=match):
        read_xyz(ns_cloud(**overrides))


def test_format_errors_of_real_messages_and_api_misuse():
    assert issubclass(PointCloudFormatError, ValueError)
    no_z = cloud_msg([field("x", 0, FLOAT32), field("y", 4, FLOAT32)], bytes(8), width=1, point_step=8)
    with pytest.raises(PointCloudFormatError, match="no z field"):
        read_xyz(no_z)
    with pytest.raises(PointCloudFormatError, match="missing attribute"):
        read_points(SimpleNamespace(width=1))
    with pytest.raises(PointCloudFormatError, match="not in the cloud"):
        read_points(ns_cloud(), ["intensity"])
    with pytest.raises(PointCloudFormatError, match="out of range"):
        read_points(ns_cloud(), uvs=[5])
    organised = ns_cloud(height=2, width=1, row_step=12,
                         data=struct.pack("<6f", 1, 2, 3, float("nan"), 0, 0))
    with pytest.raises(PointCloudFormatError, match="cannot reshape"):
        read_points(organised, skip_nans=True, reshape_organized_cloud=True)
    header = Header()
    with pytest.raises(PointCloudFormatError, match="do not match"):
        create_cloud_xyz32(header, np.zeros((3, 4)))
    with pytest.raises(PointCloudFormatError, match="do not match the PointFields"):
        create_cloud_xyz32(header, np.zeros(3, dtype=[("a", "f4"), ("b", "f4"), ("c", "f4")]))
    with pytest.raises(PointCloudFormatError, match="at most 2"):
        create_cloud_xyz32(header, np.zeros((2, 2, 2, 3)))
    with pytest.raises(PointCloudFormatError, match="numeric"):
        create_cloud_xyz32(header, [["a", "b", "c"]])
    with pytest.raises(PointCloudFormatError, match="unknown datatype"):
        point_fields([("x", 42)])
    with pytest.raises(PointCloudFormatError, match="beyond point_step"):
        create_cloud(header, [field("x", 0, FLOAT64)], np.zeros((1, 1)), point_step=4)
