"""msg_tools.real_sweeps on missing / corrupt data files, and ``python -m msg_tools.record kitti00`` on them."""
import numpy as np
import pytest

from msg_tools import record
from msg_tools.errors import DataFileError
from msg_tools.real_sweeps import KITTI00, kitti00_pairs, kitti360_sweeps


def _shared_with(tmp_path, writer):
    path = tmp_path / KITTI00
    path.parent.mkdir(parents=True)
    writer(path)
    return tmp_path


@pytest.mark.parametrize("writer,needle", [
    (lambda p: None, "not found"),
    (lambda p: p.write_bytes(b"not an npz"), "not a readable npz"),
    (lambda p: np.savez(p, frames=np.array([1, 2])), "lacks the arrays"),
    (lambda p: np.savez(p, frames=np.array([1, 2]), poses_velodyne=np.zeros((2, 4, 4))), "scan_<frame>"),
])
def test_bad_data_files_raise_a_named_error(tmp_path, writer, needle, capsys):
    shared = _shared_with(tmp_path, writer)
    with pytest.raises(DataFileError, match=needle):
        kitti00_pairs(shared)
    with pytest.raises(SystemExit) as exit_info:
        record.main(["kitti00", "--shared", str(shared), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2 and str(tmp_path) in capsys.readouterr().err


def test_missing_kitti360_is_a_named_error(tmp_path):
    with pytest.raises(DataFileError, match="kitti360_sweeps.npz not found"):
        kitti360_sweeps(tmp_path)
