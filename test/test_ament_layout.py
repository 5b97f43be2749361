"""The package installs the way colcon's ament_python build does it."""
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_setup_py_install_puts_registrar_where_ros2_run_looks(repo_root: Path, tmp_path: Path) -> None:
    prefix = tmp_path / "install"
    build = tmp_path / "build"
    # What colcon's ament_python task runs: setup.py install into the prefix, honouring setup.cfg.
    cmd = [sys.executable, "setup.py", "-q", "build", "--build-base", str(build), "egg_info", "--egg-base", str(tmp_path),
           "install", "--prefix", str(prefix), "--single-version-externally-managed", "--record", str(tmp_path / "rec.txt")]
    proc = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (prefix / "lib" / "regtr_ros" / "registrar").is_file()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "regtr_ros").is_file()
    assert (prefix / "share" / "regtr_ros" / "package.xml").is_file()
    assert (prefix / "share" / "regtr_ros" / "config" / "fastdds.xml").is_file()  # the launch file's profile
    site = next((prefix / "lib").glob("python3*/site-packages"))
    for package in ("regtr_core", "msg_tools", "regtr_ros"):
        assert (site / package / "__init__.py").is_file()
    assert (site / "regtr_ros" / "config" / "fastdds.xml").is_file()  # regtr_ros.live.LARGE_DATA_PROFILE


def test_package_xml_declares_the_ros_dependencies(repo_root: Path) -> None:
    import xml.etree.ElementTree as ET

    root = ET.parse(repo_root / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "regtr_ros"
    assert root.findtext("license") == "MIT"
    assert root.find("export/build_type").text == "ament_python"
    exec_deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "nav_msgs", "visualization_msgs", "diagnostic_msgs", "std_srvs"} <= exec_deps
    assert "python3-pytest" in {e.text for e in root.findall("test_depend")}


@pytest.mark.slow
def test_colcon_build_installs_an_ament_python_package(repo_root: Path, tmp_path: Path) -> None:
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.skip("colcon-core is not installed in this environment")
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "regtr_ros").symlink_to(repo_root, target_is_directory=True)
    proc = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    prefix = tmp_path / "install" / "regtr_ros"
    assert (prefix / "lib" / "regtr_ros" / "registrar").is_file()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "regtr_ros").is_file()
