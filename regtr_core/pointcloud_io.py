"""Point-cloud file readers: .ply, .pcd (open3d), .npy, .npz, and the 3DMatch ``.pth`` fragments.

numpy + open3d only (open3d is imported on first use; torch is never imported), so ROS-side
tools can use it.  Every reader returns the xyz coordinates as an (N, 3) float32 array in the
file's own frame and units, in file order; anything that cannot be read raises
:class:`regtr_core.errors.PointCloudFileError`.

The 3DMatch ``.pth`` fragments are legacy (pre-zip) ``torch.save`` files of a float64 numpy
array: four successive pickles (magic number, protocol version, system info, the array).  They
are read with a restricted unpickler that can only rebuild numpy arrays, so a crafted file
cannot execute code; the zip-based ``torch.save`` layout is read the same way (``data.pkl``).
"""
from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from regtr_core.errors import PointCloudFileError

try:  # numpy >= 2 moved numpy.core to numpy._core; pickles name either
    from numpy._core.multiarray import _reconstruct
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.multiarray import _reconstruct

SUFFIXES = (".ply", ".pcd", ".npy", ".npz", ".pth")
NPZ_KEYS = ("points", "xyz", "pcd")

_TORCH_LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
_TORCH_LEGACY_PROTOCOL = 1001


def load_points(path: Union[str, Path]) -> np.ndarray:
    """Read the xyz coordinates of a point-cloud file.

    path: .ply / .pcd (any variant open3d reads), .npy (array (N, >=3)), .npz (key ``points``,
    ``xyz`` or ``pcd``, or its only array; (N, >=3)), .pth (3DMatch fragment, numpy array
    (N, >=3)).  Extra columns (normals, colours) are dropped.
    Returns (N, 3) float32, N >= 1, file frame and units, file order.
    Raises PointCloudFileError for a missing, unreadable, empty or unsupported file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _READERS:
        raise PointCloudFileError(f"{path}: unsupported point-cloud format {suffix or '(none)'!r}; "
                                  f"supported: {', '.join(SUFFIXES)}")
    if not path.is_file():
        raise PointCloudFileError(f"{path}: no such file")
    try:
        array = _READERS[suffix](path)
    except PointCloudFileError:
        raise
    except (OSError, ValueError, EOFError, KeyError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise PointCloudFileError(f"{path}: cannot read {suffix} file ({exc})") from exc
    return _xyz(array, path)


def load_info_pickle(path: Union[str, Path]) -> dict[str, Any]:
    """Read a 3DMatch / Predator ``*_info.pkl`` safely.

    Returns the pickled dict: ``src``, ``tgt`` (relative fragment paths), ``rot`` (K, 3, 3),
    ``trans`` (K, 3, 1) mapping each listed src fragment into the listed tgt frame, ``overlap``.
    Only dicts, lists, strings, numpy arrays and numpy scalars can be rebuilt; any other global
    is refused.  Raises PointCloudFileError for a missing, foreign or malformed file.
    """
    path = Path(path)
    if not path.is_file():
        raise PointCloudFileError(f"{path}: no such 3DMatch info file")
    try:
        info = _InfoUnpickler(io.BytesIO(path.read_bytes()), encoding="latin1").load()
    except (pickle.UnpicklingError, EOFError, AttributeError, TypeError, IndexError, ValueError) as exc:
        raise PointCloudFileError(f"{path}: not a readable 3DMatch info pickle ({exc})") from exc
    if not isinstance(info, dict) or not {"src", "tgt", "rot", "trans"} <= set(info):
        raise PointCloudFileError(f"{path}: expected a dict with src, tgt, rot, trans")
    return info


def _numpy_scalar(dtype: np.dtype, data: bytes = b"") -> Any:
    """Stand-in for ``numpy.core.multiarray.scalar``: a numpy scalar from its raw bytes."""
    if dtype.hasobject:
        raise pickle.UnpicklingError("object scalars are not allowed in a 3DMatch info file")
    return np.frombuffer(data, dtype=dtype, count=1)[0] if data else dtype.type(0)


_INFO_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy.core.multiarray", "scalar"): _numpy_scalar,
    ("numpy._core.multiarray", "scalar"): _numpy_scalar,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}


class _InfoUnpickler(pickle.Unpickler):
    """Rebuilds containers, strings, numpy arrays and numpy scalars; refuses every other global."""

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _INFO_GLOBALS[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"global '{module}.{name}' is not allowed in a 3DMatch info file") from None


def _xyz(array: Any, path: Path) -> np.ndarray:
    """Columns 0-2 of a numeric (N, >=3) array as float32; raise PointCloudFileError otherwise."""
    if not isinstance(array, np.ndarray):
        raise PointCloudFileError(f"{path}: holds a {type(array).__name__}, not a numpy array")
    if array.dtype.kind not in "fiu" or array.ndim != 2 or array.shape[1] < 3:
        raise PointCloudFileError(f"{path}: expected a numeric (N, 3) array, got shape "
                                  f"{tuple(array.shape)} dtype {array.dtype}")
    if array.shape[0] == 0:
        raise PointCloudFileError(f"{path}: contains no points")
    return np.ascontiguousarray(array[:, :3], dtype=np.float32)


# ---------------------------------------------------------------------------------------------
# per-format readers (return a numpy array; errors surface as exceptions)

def _read_open3d(path: Path) -> np.ndarray:
    import open3d as o3d  # heavy import, done on first use

    _check_complete(path)  # open3d returns partial / garbage points for truncated files
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.io.read_point_cloud(str(path), format=path.suffix.lower()[1:], print_progress=False)
    points = np.asarray(cloud.points)
    if points.shape[0] == 0:
        raise PointCloudFileError(f"{path}: open3d read no points (corrupt or empty file)")
    return points


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _header(path: Path, last_keyword: bytes) -> tuple[list[list[str]], int, int]:
    """Header lines (split into words) up to the line starting with ``last_keyword``, the byte
    offset where the data starts, and the file size."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    lines, offset = [], 0
    for raw in head.split(b"\n"):
        offset += len(raw) + 1
        words = raw.decode("ascii", errors="replace").split()
        lines.append(words)
        if words and words[0].encode() == last_keyword:
            return lines, offset, size
    raise PointCloudFileError(f"{path}: no complete header ('{last_keyword.decode()}' line missing)")


def _ascii_complete(path: Path, offset: int, rows: int, values_per_row: int) -> bool:
    """Whether an ASCII body holds ``rows`` non-empty lines, the last of them with all its values
    (a cut inside the very last number cannot be told apart from a shorter number)."""
    count, last = 0, b""
    with open(path, "rb") as f:
        f.seek(offset)
        for line in f:
            if line.strip():
                count, last = count + 1, line
    return count > rows or (count == rows and len(last.split()) >= values_per_row)


def _check_complete(path: Path) -> None:
    """Raise PointCloudFileError when a .ply / .pcd file holds fewer points than its header says."""
    if path.suffix.lower() == ".ply":
        lines, offset, size = _header(path, b"end_header")
        fmt = next((w[1] for w in lines if w[:1] == ["format"] and len(w) > 1), None)
        # per element: name, count, row bytes (-1: has list properties), number of properties
        elements: list[tuple[str, int, int, int]] = []
        for w in lines:
            if w[:1] == ["element"] and len(w) == 3 and w[2].isdigit():
                elements.append((w[1], int(w[2]), 0, 0))
            elif w[:1] == ["property"] and len(w) > 2 and elements:
                name, count, row, n_props = elements[-1]
                width = _PLY_SIZES.get(w[1], 0) if w[1] != "list" else -1
                elements[-1] = (name, count, -1 if row < 0 or width <= 0 else row + width, n_props + 1)
        names = [e[0] for e in elements]
        if fmt is None or "vertex" not in names:
            raise PointCloudFileError(f"{path}: PLY header has no format line or no vertex element")
        before = elements[:names.index("vertex") + 1]
        if fmt == "ascii":
            if not _ascii_complete(path, offset, sum(e[1] for e in before), before[-1][3]):
                raise PointCloudFileError(f"{path}: truncated PLY (fewer data lines than announced)")
        elif all(e[2] >= 0 for e in before) and size - offset < sum(e[1] * e[2] for e in before):
            raise PointCloudFileError(f"{path}: truncated PLY ({size - offset} data bytes, header "
                                      f"announces {sum(e[1] * e[2] for e in before)})")
    else:
        lines, offset, size = _header(path, b"DATA")
        fields = {w[0]: w[1:] for w in lines if w}
        try:
            points = int(fields["POINTS"][0])
            counts = [int(c) for c in fields.get("COUNT", ["1"] * len(fields["SIZE"]))]
            row = sum(int(a) * c for a, c in zip(fields["SIZE"], counts))
            data = fields["DATA"][0]
        except (KeyError, IndexError, ValueError) as exc:
            raise PointCloudFileError(f"{path}: malformed PCD header ({exc})") from None
        if data == "ascii":
            complete = _ascii_complete(path, offset, points, sum(counts))
        elif data == "binary":
            complete = size - offset >= points * row
        else:  # binary_compressed: uint32 compressed size, uint32 raw size, then the payload
            with open(path, "rb") as f:
                f.seek(offset)
                sizes = np.frombuffer(f.read(8), dtype="<u4")
            complete = sizes.size == 2 and sizes[1] == points * row and size - offset - 8 >= sizes[0]
        if not complete:
            raise PointCloudFileError(f"{path}: truncated PCD (less data than its header announces)")


def _read_npy(path: Path) -> np.ndarray:
    return np.load(path, allow_pickle=False)


def _read_npz(path: Path) -> np.ndarray:
    with np.load(path, allow_pickle=False) as archive:
        names = archive.files
        for key in NPZ_KEYS:
            if key in names:
                return archive[key]
        if len(names) == 1:
            return archive[names[0]]
    raise PointCloudFileError(f"{path}: no array named {' / '.join(NPZ_KEYS)} among {names} "
                              "and more than one array")


def _read_pth(path: Path) -> Any:
    if zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as archive:
            pickles = [n for n in archive.namelist() if n.endswith("/data.pkl") or n == "data.pkl"]
            if len(pickles) != 1:
                raise PointCloudFileError(f"{path}: zip file is not a torch.save archive")
            return _restricted_load(io.BytesIO(archive.read(pickles[0])), path)
    with open(path, "rb") as f:
        if _restricted_load(f, path) != _TORCH_LEGACY_MAGIC:
            raise PointCloudFileError(f"{path}: not a torch .pth file (bad magic number)")
        if _restricted_load(f, path) != _TORCH_LEGACY_PROTOCOL:
            raise PointCloudFileError(f"{path}: unsupported legacy torch protocol version")
        _restricted_load(f, path)  # system info dict (endianness, type sizes)
        return _restricted_load(f, path)


_READERS: dict[str, Callable[[Path], Any]] = {
    ".ply": _read_open3d, ".pcd": _read_open3d, ".npy": _read_npy, ".npz": _read_npz, ".pth": _read_pth,
}


# ---------------------------------------------------------------------------------------------
# restricted unpickling

def _latin1_encode(text: str, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as numpy array pickles use it (raw bytes stored as latin-1 text)."""
    if encoding not in ("latin1", "latin-1"):
        raise pickle.UnpicklingError(f"_codecs.encode with encoding {encoding!r} is not allowed")
    return text.encode("latin1")


_ALLOWED_GLOBALS: dict[tuple[str, str], Callable[[], Any]] = {
    ("numpy.core.multiarray", "_reconstruct"): lambda: _reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): lambda: _reconstruct,
    ("numpy", "ndarray"): lambda: np.ndarray,
    ("numpy", "dtype"): lambda: np.dtype,
    ("_codecs", "encode"): lambda: _latin1_encode,
}


class _ArrayUnpickler(pickle.Unpickler):
    """Unpickler that can only rebuild numpy arrays (no other globals, no persistent ids)."""

    def find_class(self, module: str, name: str) -> Any:
        factory = _ALLOWED_GLOBALS.get((module, name))
        if factory is None:
            raise pickle.UnpicklingError(f"global '{module}.{name}' is not allowed in a point-cloud file "
                                         "(only numpy arrays can be read)")
        return factory()

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("torch tensors / storages are not supported, only numpy arrays")


def _restricted_load(f: io.BufferedIOBase, path: Path) -> Any:
    try:
        return _ArrayUnpickler(f).load()
    except pickle.UnpicklingError as exc:
        raise PointCloudFileError(f"{path}: refused or unreadable pickle ({exc})") from exc
    except (EOFError, AttributeError, TypeError, ValueError, IndexError) as exc:
        raise PointCloudFileError(f"{path}: truncated or corrupt pickle ({type(exc).__name__}: {exc})") from exc
