"""sensor_msgs/PointCloud2 <-> numpy, vectorised (no per-point Python loop).

Public behaviour follows ``sensor_msgs_py.point_cloud2`` (ROS 2 Jazzy): ``read_points`` returns a
structured array whose field names are the PointField names (``name_0 .. name_{count-1}`` for
``count > 1``, ``unnamed_field_<i>`` for empty names), ``read_points_numpy`` the unstructured
version, ``create_cloud`` / ``create_cloud_xyz32`` build a real ``sensor_msgs.msg.PointCloud2``.

Differences from the upstream helper, all on inputs upstream mishandles:

* ``row_step`` padding is honoured (upstream ignores ``row_step``);
* big-endian data is byte-swapped into a copy (upstream swaps the message buffer in place);
* ``skip_nans`` checks for NaN even when ``is_dense`` claims the cloud has none;
* organised clouds are shaped ``(height, width)`` (row-major, as the message stores them); upstream
  reshapes to ``(width, height)``, and ``create_cloud`` takes ``(height, width)`` arrays likewise;
* inconsistent messages raise :class:`PointCloudFormatError` instead of ``AssertionError`` or a
  numpy buffer error.

Messages are duck-typed: rclpy messages and messages deserialised by ``rosbags`` both work
(``data`` may be ``array.array``, ``bytes``, a numpy uint8 array or a list of ints).
"""
from __future__ import annotations

import array
import sys
from dataclasses import dataclass
from typing import Any, Iterable, Optional, Sequence

import numpy as np

from msg_tools.errors import PointCloudFormatError

INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
DATATYPE_CODES = {INT8: "i1", UINT8: "u1", INT16: "i2", UINT16: "u2",
                  INT32: "i4", UINT32: "u4", FLOAT32: "f4", FLOAT64: "f8"}
DUMMY_FIELD_PREFIX = "unnamed_field"
MAX_CLOUD_BYTES = 1 << 32  # row_step and height are uint32; refuse anything claiming more than 4 GiB
_PACK_BLOCK = 16384  # points per block when create_cloud writes fields


@dataclass(frozen=True)
class _Field:
    name: str
    offset: int
    datatype: int
    count: int


@dataclass(frozen=True)
class _Layout:
    height: int
    width: int
    point_step: int
    row_step: int
    byteorder: str  # '<' or '>'
    fields: tuple
    buffer: np.ndarray  # (>= row_step * height,) uint8

    @property
    def size(self) -> int:
        return self.height * self.width


def _int_attr(obj: Any, name: str) -> int:
    try:
        value = int(getattr(obj, name))
    except AttributeError:
        raise PointCloudFormatError(f"not a PointCloud2: missing attribute {name!r}") from None
    except (TypeError, ValueError):
        raise PointCloudFormatError(f"PointCloud2.{name} is not an integer") from None
    if value < 0:
        raise PointCloudFormatError(f"PointCloud2.{name} is negative ({value})")
    return value


def _as_field(field: Any, index: int) -> _Field:
    try:
        name = str(field.name) or f"{DUMMY_FIELD_PREFIX}_{index}"
        return _Field(name, int(field.offset), int(field.datatype), int(field.count))
    except AttributeError as err:
        raise PointCloudFormatError(f"field {index} is not a PointField ({err})") from None


def _as_uint8(data: Any) -> np.ndarray:
    """The message payload as a flat uint8 array, without copying where the buffer protocol allows."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    if isinstance(data, (list, tuple)):
        try:
            return np.asarray(data, dtype=np.uint8)
        except (OverflowError, ValueError, TypeError) as err:
            raise PointCloudFormatError(f"PointCloud2.data is not a byte sequence ({err})") from None
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        raise PointCloudFormatError(f"PointCloud2.data of type {type(data).__name__} is not bytes") from None


def dtype_from_fields(fields: Iterable[Any], point_step: Optional[int] = None,
                      byteorder: str = "=") -> np.dtype:
    """Structured numpy dtype for PointFields (``count > 1`` expands to ``name_0 .. name_{count-1}``).

    ``point_step`` becomes the itemsize (padding kept) and every field must fit inside it.
    ``byteorder`` is '<', '>' or '=' (native). Raises PointCloudFormatError on an unknown datatype,
    a count of 0, a duplicate name or a field reaching past ``point_step``.
    """
    names, formats, offsets = [], [], []
    for index, raw in enumerate(fields):
        field = raw if isinstance(raw, _Field) else _as_field(raw, index)
        code = DATATYPE_CODES.get(field.datatype)
        if code is None:
            raise PointCloudFormatError(
                f"field {field.name!r} has unknown datatype {field.datatype} (valid: 1..8)")
        if field.count < 1:
            raise PointCloudFormatError(f"field {field.name!r} has count {field.count} (must be >= 1)")
        size = int(code[1])
        end = field.offset + size * field.count
        if point_step is not None and end > point_step:
            raise PointCloudFormatError(
                f"field {field.name!r} (offset {field.offset}, {size * field.count} bytes) "
                f"extends beyond point_step {point_step}")
        for k in range(field.count):
            name = f"{field.name}_{k}" if field.count > 1 else field.name
            if name in names:
                raise PointCloudFormatError(f"duplicate field name {name!r}")
            names.append(name)
            formats.append(np.dtype(code).newbyteorder(byteorder))
            offsets.append(field.offset + k * size)
    if not names:
        raise PointCloudFormatError("PointCloud2 has no fields")
    spec: dict = {"names": names, "formats": formats, "offsets": offsets}
    if point_step is not None:
        spec["itemsize"] = point_step
    return np.dtype(spec)


def _layout(cloud: Any) -> _Layout:
    """Validate the size fields of a PointCloud2 against each other and against ``data``."""
    height, width = _int_attr(cloud, "height"), _int_attr(cloud, "width")
    point_step, row_step = _int_attr(cloud, "point_step"), _int_attr(cloud, "row_step")
    try:
        fields = tuple(_as_field(f, i) for i, f in enumerate(cloud.fields))
        big = bool(cloud.is_bigendian)
        data = cloud.data
    except AttributeError as err:
        raise PointCloudFormatError(f"not a PointCloud2: {err}") from None
    if point_step == 0 and height * width > 0:
        raise PointCloudFormatError(f"point_step is 0 for a cloud of {height}x{width} points")
    if width * point_step > row_step and height > 0:
        raise PointCloudFormatError(
            f"row_step {row_step} is smaller than width*point_step = {width}*{point_step}")
    needed = row_step * height
    if needed > MAX_CLOUD_BYTES:
        raise PointCloudFormatError(f"cloud claims {needed} bytes (row_step*height), more than 4 GiB")
    buffer = _as_uint8(data)
    if buffer.size < needed:
        raise PointCloudFormatError(
            f"data has {buffer.size} bytes, shorter than row_step*height = {row_step}*{height} = {needed}")
    return _Layout(height, width, point_step, row_step, ">" if big else "<", fields, buffer)


def _grid_view(layout: _Layout, dtype: np.dtype, offset: int = 0) -> np.ndarray:
    """(height, width) view of one item of ``dtype`` per point at byte ``offset`` inside each point."""
    if layout.size == 0:
        return np.zeros((layout.height, layout.width), dtype=dtype)
    return np.ndarray(shape=(layout.height, layout.width), dtype=dtype, buffer=layout.buffer,
                      offset=offset, strides=(layout.row_step, layout.point_step))


def _native(dtype: np.dtype) -> np.dtype:
    return dtype.newbyteorder("=")


def read_points(cloud: Any, field_names: Optional[Sequence[str]] = None, skip_nans: bool = False,
                uvs: Optional[Iterable[int]] = None, reshape_organized_cloud: bool = False) -> np.ndarray:
    """All points of ``cloud`` as a structured array in native byte order.

    Returns (height*width,) with one named field per (sub)field, or (height, width) when
    ``reshape_organized_cloud`` and height > 1. ``field_names`` selects fields, ``skip_nans`` drops
    points with a NaN in any selected floating-point field, ``uvs`` keeps the given flat indices
    (applied after ``skip_nans``, as upstream). The result may be a view of ``cloud.data``.
    """
    layout = _layout(cloud)
    dtype = dtype_from_fields(layout.fields, layout.point_step, layout.byteorder)
    points = _grid_view(layout, dtype).reshape(-1)
    if field_names is not None:
        names = list(field_names)
        missing = [n for n in names if n not in dtype.names]
        if missing:
            raise PointCloudFormatError(f"fields {missing} not in the cloud (fields: {list(dtype.names)})")
        points = points[names]
    if _native(points.dtype) != points.dtype:
        points = points.astype(_native(points.dtype))
    if skip_nans:
        keep = np.ones(points.shape[0], dtype=bool)
        for name in points.dtype.names:
            if points.dtype[name].kind == "f":
                keep &= ~np.isnan(points[name])
        if not keep.all():
            points = np.compress(keep, points, axis=0)
    if uvs is not None:
        index = uvs if isinstance(uvs, np.ndarray) else np.fromiter(uvs, dtype=np.int64)
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        if index.size and (index.min() < -points.shape[0] or index.max() >= points.shape[0]):
            raise PointCloudFormatError(f"uvs index out of range for {points.shape[0]} points")
        points = points[index]
    if reshape_organized_cloud and layout.height > 1:
        if points.shape[0] != layout.size:
            raise PointCloudFormatError(
                f"cannot reshape {points.shape[0]} points to ({layout.height}, {layout.width}); "
                "do not combine reshape_organized_cloud with skip_nans/uvs that drop points")
        points = points.reshape(layout.height, layout.width)
    return points


def read_points_numpy(cloud: Any, field_names: Optional[Sequence[str]] = None, skip_nans: bool = False,
                      uvs: Optional[Iterable[int]] = None,
                      reshape_organized_cloud: bool = False) -> np.ndarray:
    """Like :func:`read_points` but unstructured: (N, F) (or (H, W, F)) of the fields' common dtype.

    All selected fields must share one datatype, otherwise PointCloudFormatError.
    """
    from numpy.lib.recfunctions import structured_to_unstructured

    points = read_points(cloud, field_names, skip_nans, uvs, reshape_organized_cloud)
    kinds = {points.dtype[name] for name in points.dtype.names}
    if len(kinds) != 1:
        raise PointCloudFormatError(
            f"selected fields have different datatypes {sorted(str(k) for k in kinds)}; use read_points()")
    return structured_to_unstructured(points)


def read_xyz(cloud: Any, skip_nans: bool = True) -> np.ndarray:
    """The x, y, z fields as a (N, 3) float32 array in the cloud's ``header.frame_id``.

    Hot path of the node: one strided copy when x, y, z are consecutive float32 (the usual layout),
    otherwise one per axis. ``skip_nans`` drops points with a non-finite coordinate, whatever
    ``is_dense`` claims. Raises PointCloudFormatError when x, y or z is missing.
    """
    layout = _layout(cloud)
    dtype_from_fields(layout.fields, layout.point_step)  # validates every field, not only x/y/z
    by_name = {f.name: f for f in layout.fields}
    missing = [a for a in "xyz" if a not in by_name]
    if missing:
        raise PointCloudFormatError(
            f"cloud has no {'/'.join(missing)} field (fields: {[f.name for f in layout.fields]})")
    x, y, z = (by_name[a] for a in "xyz")
    out = np.empty((layout.size, 3), dtype=np.float32)
    grid = out.reshape(layout.height, layout.width, 3)
    if (x.datatype == y.datatype == z.datatype == FLOAT32
            and y.offset == x.offset + 4 and z.offset == x.offset + 8 and layout.size):
        view = np.ndarray(shape=(layout.height, layout.width, 3),
                          dtype=np.dtype("f4").newbyteorder(layout.byteorder), buffer=layout.buffer,
                          offset=x.offset, strides=(layout.row_step, layout.point_step, 4))
        grid[...] = view
    else:
        for axis, field in enumerate((x, y, z)):
            code = np.dtype(DATATYPE_CODES[field.datatype]).newbyteorder(layout.byteorder)
            grid[:, :, axis] = _grid_view(layout, code, field.offset)
    if skip_nans:
        finite = np.isfinite(out)
        if not finite.all():
            out = np.compress(finite[:, 0] & finite[:, 1] & finite[:, 2], out, axis=0)
    return out


def _point_field(field: Any, index: int) -> Any:
    from sensor_msgs.msg import PointField

    f = _as_field(field, index)
    return PointField(name=str(field.name), offset=f.offset, datatype=f.datatype, count=f.count)


def point_fields(spec: Sequence[tuple], point_step: Optional[int] = None) -> tuple[list, int]:
    """PointFields from ``[(name, datatype[, count]), ...]`` packed in order (no padding).

    Returns (fields, point_step): ``point_step`` defaults to the packed size and may be larger (padding).
    """
    from sensor_msgs.msg import PointField

    fields, offset = [], 0
    for item in spec:
        name, datatype = item[0], item[1]
        count = item[2] if len(item) > 2 else 1
        if datatype not in DATATYPE_CODES:
            raise PointCloudFormatError(f"field {name!r} has unknown datatype {datatype}")
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=count))
        offset += int(DATATYPE_CODES[datatype][1]) * count
    if point_step is not None and point_step < offset:
        raise PointCloudFormatError(f"point_step {point_step} smaller than the packed fields ({offset} bytes)")
    return fields, (offset if point_step is None else point_step)


def _byte_array(size: int) -> array.array:
    """A zeroed ``array.array('B')`` of ``size`` bytes (the type rclpy stores uint8[] in)."""
    return array.array("B", [0]) * size if size else array.array("B")


def _pack(points: Any, dtype: np.dtype) -> tuple[array.array, tuple]:
    """``points`` laid out as ``dtype`` in a new byte array (padding zeroed), and the point grid shape.

    Accepts a structured array with the fields' names, or numbers (..., F) / Python sequences of rows
    (one column per (sub)field, cast to the field's type). Fields are written straight into the buffer.
    """
    if isinstance(points, np.ndarray) and points.dtype.names is not None:
        if tuple(points.dtype.names) != tuple(dtype.names):
            raise PointCloudFormatError(
                f"structured array fields {points.dtype.names} do not match the PointFields {dtype.names}")
        if points.dtype == dtype:
            buf = array.array("B")
            buf.frombytes(np.ascontiguousarray(points).reshape(-1).view(np.uint8))
            return buf, points.shape
        columns, shape = [points[name] for name in dtype.names], points.shape
    else:
        values = np.asarray(points if isinstance(points, np.ndarray) else list(points))
        if values.dtype.kind not in "biuf":
            raise PointCloudFormatError(f"points must be numeric, got dtype {values.dtype}")
        nsub = len(dtype.names)
        if values.size == 0:
            values = values.reshape(0, nsub)
        if values.ndim < 2 or values.shape[-1] != nsub:
            raise PointCloudFormatError(
                f"points of shape {values.shape} do not match {nsub} (sub)fields {dtype.names}")
        columns, shape = [values[..., k] for k in range(nsub)], values.shape[:-1]
    count = int(np.prod(shape, dtype=np.int64))
    buf = _byte_array(count * dtype.itemsize)
    if count:
        out = np.frombuffer(buf, dtype=dtype)
        flat = [np.asarray(c).reshape(-1) for c in columns]
        # write the fields block by block so each block of the buffer stays in cache (3x faster on
        # padded layouts than whole-field passes)
        for start in range(0, count, _PACK_BLOCK):
            block = out[start:start + _PACK_BLOCK]
            for name, column in zip(dtype.names, flat):
                block[name] = column[start:start + _PACK_BLOCK]
    return buf, shape


def create_cloud(header: Any, fields: Sequence[Any], points: Any,
                 point_step: Optional[int] = None) -> Any:
    """A ``sensor_msgs.msg.PointCloud2`` holding ``points`` laid out by ``fields``.

    ``points``: structured array with the fields' names, or (N, F) / (H, W, F) numbers (one column
    per (sub)field, cast to each field's type), or a sequence of per-point sequences. A 2-D structured
    array (H, W) gives an organised cloud (height H, width W). ``point_step`` adds trailing padding
    (zero bytes). The cloud is native-endian, ``is_dense=False``, ``row_step = point_step * width``.
    """
    from sensor_msgs.msg import PointCloud2

    dtype = dtype_from_fields(fields, point_step)
    buf, shape = _pack(points, dtype)
    if len(shape) > 2:
        raise PointCloudFormatError(f"points have {len(shape)} dimensions; at most 2 (height, width)")
    height, width = shape if len(shape) == 2 else (1, shape[0] if shape else 1)
    cloud = PointCloud2(header=header, height=height, width=width, is_dense=False,
                        is_bigendian=sys.byteorder != "little",
                        fields=[_point_field(f, i) for i, f in enumerate(fields)],
                        point_step=dtype.itemsize, row_step=dtype.itemsize * width)
    cloud.data = buf
    return cloud


def create_cloud_xyz32(header: Any, points: Any) -> Any:
    """A PointCloud2 with float32 x, y, z (offsets 0, 4, 8; point_step 12) from (N, 3) or (H, W, 3)."""
    fields, _ = point_fields([("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32)])
    return create_cloud(header, fields, points)
