"""requirements.lock: scripts/bootstrap.sh installs exactly its versions, and .venv holds exactly them."""
import hashlib
import importlib.metadata
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]
LOCK = REPO / "requirements.lock"
LOOSE = ("requirements.txt", "requirements-test.txt")
STAMPED = ("setup.py", "setup.cfg", *LOOSE, "requirements.lock")  # bootstrap reinstalls when one changes
PROJECT = "regtr-ros"  # the editable install of this repository is not locked


def _lines(path: Path) -> list[str]:
    return [line.split("#", 1)[0].strip() for line in path.read_text().splitlines() if line.split("#", 1)[0].strip()]


def locked() -> dict[str, str]:
    """{canonical name: version} of requirements.lock; every line must be an exact ``name==version`` pin."""
    pins: dict[str, str] = {}
    for line in _lines(LOCK):
        req = Requirement(line)
        spec = list(req.specifier)
        assert len(spec) == 1 and spec[0].operator == "==" and not req.marker and not req.url, \
            f"requirements.lock: {line!r} is not an exact pin"
        name = canonicalize_name(req.name)
        assert name not in pins, f"requirements.lock pins {req.name} twice"
        pins[name] = spec[0].version
    return pins


def installed() -> dict[str, str]:
    """{canonical name: version} of the distributions pip installed into this interpreter's site-packages
    (the project's editable install left out; packages that a .pth file adds from elsewhere, e.g. a local
    colcon build, are not pip's and not locked)."""
    site = {Path(sysconfig.get_paths()[key]).resolve() for key in ("purelib", "platlib")}
    found: dict[str, set] = {}
    for dist in importlib.metadata.distributions():
        if Path(dist.locate_file("")).resolve() not in site:
            continue
        found.setdefault(canonicalize_name(dist.metadata["Name"]), set()).add(dist.version)
    found.pop(PROJECT, None)
    twice = {name: sorted(v) for name, v in found.items() if len(v) > 1}
    assert not twice, f"installed in several versions at once: {twice}"
    return {name: versions.pop() for name, versions in found.items()}


def test_lock_pins_the_loose_requirements():
    pins = locked()
    assert {"pip", "setuptools", "wheel", "torch", "numpy", "scipy", "open3d", "mcap", "rosbags"} <= set(pins)
    for name in LOOSE:
        for line in _lines(REPO / name):
            req = Requirement(line)
            key = canonicalize_name(req.name)
            assert key in pins, f"{name}: {req.name} is not in requirements.lock (run bash scripts/lock.sh)"
            assert req.specifier.contains(pins[key], prereleases=True), \
                f"{name}: {line} but requirements.lock has {pins[key]} (run bash scripts/lock.sh)"


@pytest.mark.skipif(Path(sys.prefix).resolve() != (REPO / ".venv").resolve(),
                    reason="not the .venv of scripts/bootstrap.sh")
def test_venv_holds_exactly_the_locked_versions():
    pins, have = locked(), installed()
    wrong = {name: (version, have.get(name)) for name, version in pins.items() if have.get(name) != version}
    assert not wrong, f"locked vs installed (rerun bash scripts/bootstrap.sh): {wrong}"
    extra = sorted(set(have) - set(pins))
    assert not extra, f"installed but not locked (refresh with bash scripts/lock.sh): {extra}"


STUB = """#!/usr/bin/env bash
# stands in for .venv/bin/python: logs the call; "-c 'import ...'" answers $STUB_IMPORT_RC
echo "$*" >> "$STUB_LOG"
[[ "$1" == -c ]] && exit "${STUB_IMPORT_RC:-0}"
exit 0
"""


def repo_with_stub_python(tmp_path: Path) -> Path:
    """A copy of the repository's set-up files under ``tmp_path/repo`` whose .venv/bin/python is :data:`STUB` and
    whose other set-up scripts do nothing."""
    repo = tmp_path / "repo"
    (repo / "scripts").mkdir(parents=True)
    for script in (REPO / "scripts").glob("*.sh"):  # the other set-up steps bootstrap calls: no-ops here
        (repo / "scripts" / script.name).write_text("exit 0\n")
    shutil.copy2(REPO / "scripts" / "bootstrap.sh", repo / "scripts" / "bootstrap.sh")
    for name in STAMPED:
        shutil.copy2(REPO / name, repo / name)
    python = repo / ".venv" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.write_text(STUB)
    python.chmod(0o755)
    return repo


def test_bootstrap_installs_from_the_lock(tmp_path):
    """scripts/bootstrap.sh (run in a copy of the repository, .venv/bin/python a stub that logs its calls)
    installs pip / setuptools / wheel and the package constrained by requirements.lock, build
    dependencies included, without filling pip's cache, and reinstalls when the lock changes."""
    repo = repo_with_stub_python(tmp_path)
    log = tmp_path / "calls.log"
    env = {**os.environ, "PYTHON": sys.executable, "STUB_LOG": str(log)}

    def bootstrap() -> list[str]:
        log.write_text("")
        run = subprocess.run(["bash", str(repo / "scripts" / "bootstrap.sh")], env=env, capture_output=True,
                             text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        return [line for line in log.read_text().splitlines() if line.startswith("-m pip")]

    assert bootstrap() == ["-m pip install -q --no-cache-dir -c requirements.lock pip setuptools wheel",
                           "-m pip install -q --no-cache-dir -c requirements.lock --build-constraint requirements.lock "
                           "-e .[test]"]
    stamp = (repo / ".venv" / ".regtr_ros_installed").read_text().strip()
    assert stamp == hashlib.sha256(b"".join((repo / name).read_bytes() for name in STAMPED)).hexdigest()
    assert bootstrap() == []  # unchanged: no reinstall
    with open(repo / "requirements.lock", "a") as lock:
        lock.write("# changed\n")
    assert len(bootstrap()) == 2


def test_bootstrap_refuses_to_start_an_install_that_cannot_fit(tmp_path):
    """Before installing, bootstrap checks the free disk space (``df``; a stub here reports 2 GiB) and stops with
    a one-line error naming what it needs, instead of failing inside pip with "No space left on device"."""
    repo = repo_with_stub_python(tmp_path)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "df").write_text("#!/bin/sh\necho 'Filesystem 1024-blocks Used Available Capacity Mounted on'\n"
                                "echo '/dev/x 100000000 97902848 2097152 98% /'\n")
    (bin_dir / "df").chmod(0o755)
    log = tmp_path / "calls.log"
    env = {**os.environ, "PYTHON": sys.executable, "STUB_LOG": str(log), "PATH": f"{bin_dir}:{os.environ['PATH']}"}
    run = subprocess.run(["bash", str(repo / "scripts" / "bootstrap.sh")], env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1
    assert "installing needs about" in run.stderr and "2 GiB are free" in run.stderr
    calls = log.read_text().splitlines() if log.exists() else []
    assert not any(call.startswith("-m pip") for call in calls)
