"""The launch file gives every process it starts the shipped Fast DDS profile, before the driver and the node,
unless the user set a profile of their own.

There is no ``launch`` / ``launch_ros`` wheel, so the file runs against recording stand-ins of the launch
classes it uses (a full ROS 2 install runs it for real); what is checked is the order and the arguments of
the actions it returns."""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "regtr_ros" / "launch" / "registrar.launch.py"


class Action:
    """Records its class name, positional and keyword arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


def _stand_ins(share: Path) -> dict[str, types.ModuleType]:
    names = {"launch": ["LaunchDescription"],
             "launch.actions": ["DeclareLaunchArgument", "IncludeLaunchDescription", "SetEnvironmentVariable"],
             "launch.conditions": ["IfCondition"],
             "launch.launch_description_sources": ["AnyLaunchDescriptionSource"],
             "launch.substitutions": ["LaunchConfiguration", "NotEqualsSubstitution"],
             "launch_ros.actions": ["Node"]}
    modules = {}
    for module, classes in names.items():
        mod = types.ModuleType(module)
        for cls in classes:
            setattr(mod, cls, type(cls, (Action,), {}))
        modules[module] = mod
    modules["launch_ros"] = types.ModuleType("launch_ros")
    packages = types.ModuleType("ament_index_python.packages")
    packages.get_package_share_directory = lambda name: str(share / name)
    modules["ament_index_python.packages"] = packages
    return modules


def _actions(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[Action]:
    for name, module in _stand_ins(tmp_path).items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("registrar_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return list(module.generate_launch_description().args[0])


def test_launch_sets_the_profile_before_the_driver_and_the_node(monkeypatch, tmp_path):
    actions = [a for a in _actions(monkeypatch, tmp_path) if type(a).__name__ != "DeclareLaunchArgument"]
    kinds = [type(a).__name__ for a in actions]
    assert kinds == ["SetEnvironmentVariable", "SetEnvironmentVariable", "IncludeLaunchDescription", "Node"]
    profile = str(tmp_path / "regtr_ros" / "config" / "fastdds.xml")
    assert {a.args for a in actions[:2]} == {("FASTRTPS_DEFAULT_PROFILES_FILE", profile),
                                             ("FASTDDS_DEFAULT_PROFILES_FILE", profile)}
    # the profile can be switched off, the driver is optional
    assert all(type(a.kwargs["condition"]).__name__ == "IfCondition" for a in actions[:3])


def test_launch_keeps_a_profile_the_user_set(monkeypatch, tmp_path):
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", "/home/user/my_profile.xml")
    kinds = [type(a).__name__ for a in _actions(monkeypatch, tmp_path)]
    assert "SetEnvironmentVariable" not in kinds and kinds[-2:] == ["IncludeLaunchDescription", "Node"]
