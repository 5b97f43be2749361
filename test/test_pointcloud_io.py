"""Point-cloud file readers: round trips per format, the real 3DMatch .pth fragments, refusal of
malicious pickles, and clear errors for missing / corrupt / unsupported files."""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from regtr_core.errors import PointCloudFileError
from regtr_core.pointcloud_io import load_info_pickle, load_points

LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
SYS_INFO = {"protocol_version": 1001, "little_endian": True, "type_sizes": {"short": 2, "int": 4, "long": 4}}


@pytest.fixture(scope="module")
def cloud() -> np.ndarray:
    return np.random.default_rng(0).normal(size=(257, 3)).astype(np.float32)


def write_legacy_pth(path: Path, obj: object) -> None:
    """The pre-zip torch.save layout: magic, protocol, system info, then the object (4 pickles)."""
    with open(path, "wb") as f:
        for item in (LEGACY_MAGIC, 1001, SYS_INFO, obj):
            pickle.dump(item, f, protocol=2)


def test_ply_and_pcd_round_trip(tmp_path, cloud):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.astype(np.float64)))
    for name, ascii_ in (("c.ply", False), ("c_ascii.ply", True), ("c.pcd", False), ("c_ascii.pcd", True)):
        assert o3d.io.write_point_cloud(str(tmp_path / name), pcd, write_ascii=ascii_)
        out = load_points(tmp_path / name)
        assert out.dtype == np.float32 and out.shape == cloud.shape
        np.testing.assert_allclose(out, cloud, rtol=0, atol=1e-5 if ascii_ else 0)


def test_npy_round_trip_and_extra_columns(tmp_path, cloud):
    np.save(tmp_path / "c.npy", cloud.astype(np.float64))
    assert np.array_equal(load_points(tmp_path / "c.npy"), cloud)
    with_normals = np.concatenate([cloud, np.ones_like(cloud)], axis=1)
    np.save(tmp_path / "n.npy", with_normals)
    assert np.array_equal(load_points(tmp_path / "n.npy"), cloud)
    np.save(tmp_path / "i.npy", (cloud * 100).astype(np.int32))
    assert load_points(tmp_path / "i.npy").dtype == np.float32


@pytest.mark.parametrize("key", ["points", "xyz", "pcd", "anything"])
def test_npz_keys(tmp_path, cloud, key):
    np.savez(tmp_path / "c.npz", **{key: cloud})
    assert np.array_equal(load_points(tmp_path / "c.npz"), cloud)


def test_npz_prefers_points_key_and_rejects_ambiguous(tmp_path, cloud):
    np.savez(tmp_path / "a.npz", colors=np.zeros_like(cloud), points=cloud)
    assert np.array_equal(load_points(tmp_path / "a.npz"), cloud)
    np.savez(tmp_path / "b.npz", a=cloud, b=cloud)
    with pytest.raises(PointCloudFileError, match="more than one array"):
        load_points(tmp_path / "b.npz")


def test_npy_object_array_is_refused(tmp_path):
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(PointCloudFileError):
        load_points(tmp_path / "o.npy")


def test_pth_legacy_round_trip(tmp_path, cloud):
    write_legacy_pth(tmp_path / "c.pth", cloud.astype(np.float64))
    assert np.array_equal(load_points(tmp_path / "c.pth"), cloud)


def test_real_3dmatch_fragments(shared_dir):
    """Demo fragments (legacy torch pickles of float64 arrays) == the conformance network inputs."""
    frag = shared_dir / "conformance" / "data" / "indoor" / "test" / "7-scenes-redkitchen"
    expected = np.load(shared_dir / "conformance" / "expected" / "3dmatch_pair0_seed1234_canonical.npz")
    assert np.array_equal(load_points(frag / "cloud_bin_0.pth"), expected["src_xyz"])
    assert np.array_equal(load_points(frag / "cloud_bin_5.pth"), expected["tgt_xyz"])


def test_real_modelnet_ply(shared_dir):
    demo = shared_dir / "conformance" / "data" / "modelnet_demo_data"
    expected = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234_canonical.npz")
    assert np.array_equal(load_points(demo / "modelnet_test_2_0.ply"), expected["src_xyz"])


class _RunsCode:
    """Pickles to ``os.system(...)``: must never be executed by the reader."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_malicious_legacy_pth_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    write_legacy_pth(tmp_path / "evil.pth", _RunsCode(marker))
    with pytest.raises(PointCloudFileError, match="not allowed"):
        load_points(tmp_path / "evil.pth")
    assert not marker.exists()


def test_malicious_header_pickle_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    with open(tmp_path / "evil.pth", "wb") as f:
        pickle.dump(_RunsCode(marker), f, protocol=2)
    with pytest.raises(PointCloudFileError, match="not allowed"):
        load_points(tmp_path / "evil.pth")
    assert not marker.exists()


def test_codecs_encode_only_latin1(tmp_path):
    """numpy pickles call _codecs.encode(text, 'latin1'); any other codec is refused."""
    payload = b"\x80\x02c_codecs\nencode\nX\x01\x00\x00\x00aX\x0b\x00\x00\x00rot_13_junk\x86R."
    with open(tmp_path / "codec.pth", "wb") as f:
        for item in (LEGACY_MAGIC, 1001, SYS_INFO):
            pickle.dump(item, f, protocol=2)
        f.write(payload)
    with pytest.raises(PointCloudFileError, match="encoding"):
        load_points(tmp_path / "codec.pth")


def test_zip_torch_save_with_numpy_array(tmp_path, cloud):
    """The zip torch.save layout (data.pkl inside an archive) is read with the same restrictions."""
    path = tmp_path / "z.pth"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps(cloud, protocol=2))
        z.writestr("archive/version", "3\n")
    assert np.array_equal(load_points(path), cloud)
    evil = tmp_path / "zevil.pth"
    with zipfile.ZipFile(evil, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps(_RunsCode(tmp_path / "pwned"), protocol=2))
    with pytest.raises(PointCloudFileError, match="not allowed"):
        load_points(evil)


def test_torch_tensor_pth_is_refused_clearly(tmp_path):
    import torch

    torch.save(torch.zeros(5, 3), tmp_path / "t.pth")
    with pytest.raises(PointCloudFileError, match="numpy"):
        load_points(tmp_path / "t.pth")


@pytest.mark.parametrize("name, content", [
    ("bad.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty double x\nend_header\n\x00"),
    ("bad.pcd", b"not a pcd file"),
    ("bad.npy", b"\x93NUMPY garbage"),
    ("bad.npz", b"PK\x03\x04 truncated"),
    ("bad.pth", b"\x80\x02 truncated"),
    ("empty.npy", b""),
])
def test_corrupt_files(tmp_path, name, content):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(PointCloudFileError):
        load_points(tmp_path / name)


@pytest.mark.parametrize("name, kwargs", [("b.ply", {}), ("a.ply", {"write_ascii": True}), ("b.pcd", {}),
                                          ("a.pcd", {"write_ascii": True}), ("c.pcd", {"compressed": True})])
def test_truncated_files(tmp_path, cloud, name, kwargs):
    """open3d returns partial or garbage points for truncated files; the reader must refuse them."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.astype(np.float64)))
    o3d.io.write_point_cloud(str(tmp_path / name), pcd, **kwargs)
    data = (tmp_path / name).read_bytes()
    for cut in (len(data) // 2, len(data) - 30):
        (tmp_path / name).write_bytes(data[:cut])
        with pytest.raises(PointCloudFileError, match="truncated"):
            load_points(tmp_path / name)


def test_wrong_shapes_and_empty(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros(9, np.float32))
    np.save(tmp_path / "two.npy", np.zeros((4, 2), np.float32))
    np.save(tmp_path / "none.npy", np.zeros((0, 3), np.float32))
    np.save(tmp_path / "str.npy", np.array([["a", "b", "c"]]))
    for name in ("flat.npy", "two.npy", "none.npy", "str.npy"):
        with pytest.raises(PointCloudFileError):
            load_points(tmp_path / name)


def test_missing_and_unsupported(tmp_path):
    with pytest.raises(PointCloudFileError, match="no such file"):
        load_points(tmp_path / "missing.ply")
    (tmp_path / "c.xyz").write_text("0 0 0\n")
    with pytest.raises(PointCloudFileError, match="unsupported"):
        load_points(tmp_path / "c.xyz")
    (tmp_path / "dir.npy").mkdir()
    with pytest.raises(PointCloudFileError):
        load_points(tmp_path / "dir.npy")


def test_module_does_not_import_torch():
    code = "import sys, regtr_core.pointcloud_io; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1],
                   env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})


def test_real_info_pickle(shared_dir):
    info = load_info_pickle(shared_dir / "conformance" / "data" / "3dmatch_info" / "test_3DMatch_info.pkl")
    assert {"src", "tgt", "rot", "trans"} <= set(info)
    assert np.asarray(info["rot"]).shape[1:] == (3, 3)
    assert len(info["src"]) == len(info["tgt"]) == len(info["rot"])


def test_malicious_info_pickle_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("echo owned",))

    path = tmp_path / "evil_info.pkl"
    path.write_bytes(pickle.dumps({"src": [Evil()], "tgt": [], "rot": [], "trans": []}))
    with pytest.raises(PointCloudFileError, match="not allowed"):
        load_info_pickle(path)
    with pytest.raises(PointCloudFileError, match="no such"):
        load_info_pickle(tmp_path / "absent.pkl")
