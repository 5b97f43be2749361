"""Session-wide test set-up: ROS stays on loopback on a random domain; shared data fixtures."""
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = Path(os.environ.get("REGTR_SHARED", REPO_ROOT.parent / "shared")).resolve()


@pytest.fixture(autouse=True)
def fast_dds_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test starts with Fast DDS's default transports (no XML profile in the environment), and a tool
    that sets the shipped profile (regtr-demo, regtr-replay --live) does not leak it into later tests."""
    from regtr_ros.live import PROFILE_VARIABLES

    for name in PROFILE_VARIABLES:
        monkeypatch.delenv(name, raising=False)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only ../shared folder (spec, conformance vectors, data); skips when absent."""
    if not (SHARED_DIR / "conformance").is_dir():
        pytest.skip(f"shared material not found at {SHARED_DIR}")
    return SHARED_DIR


@pytest.fixture(scope="session")
def conformance_weights(shared_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """Factory: ``conformance_weights("3dmatch"|"modelnet", seed=1234)`` -> path of an official-layout checkpoint."""
    cache: dict[tuple[str, int], Path] = {}
    out_dir = tmp_path_factory.mktemp("conformance_weights")

    def make(config: str, seed: int = 1234) -> Path:
        if (config, seed) not in cache:
            out = out_dir / f"{config}_{seed}.pth"
            subprocess.run(
                [sys.executable, str(shared_dir / "conformance" / "make_weights.py"),
                 str(shared_dir / "spec" / f"state_dict_{config}.tsv"), str(seed), str(out)],
                check=True, capture_output=True, timeout=300,
            )
            cache[(config, seed)] = out
        return cache[(config, seed)]

    return make


@pytest.fixture(scope="session")
def real_scene(shared_dir: Path):
    """Factory: ``real_scene(name)`` -> the ``SceneFragments`` of a ``3dmatch_real`` scene (loaded once); skips
    when ../shared lacks it."""
    from regtr_core.training.datasets.scene_fragments import SceneFragments

    root = shared_dir / "data" / "3dmatch_real"
    cache: dict[str, SceneFragments] = {}

    def load(name: str) -> SceneFragments:
        if not (root / f"{name}.npz").is_file():
            pytest.skip(f"3dmatch_real scene {name} is not in ../shared")
        if name not in cache:
            cache[name] = SceneFragments.load(root, name)
        return cache[name]

    return load


@pytest.fixture(scope="session")
def modelnet_cloud(shared_dir: Path):
    """(717, 3) float32 ModelNet demo cloud of the shared conformance data (source frame)."""
    from regtr_core.pointcloud_io import load_points

    return load_points(shared_dir / "conformance/data/modelnet_demo_data/modelnet_test_2_1.ply")
