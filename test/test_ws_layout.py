"""The workspace is laid out as real ament packages: `ros2 run <pkg> <exe>` would work.

The `ros2` CLI cannot be installed here, so this does the lookup it does: the package
prefix from the ament index, then `<prefix>/lib/<pkg>/<exe>`, and starts each executable
with --help."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from importlib.metadata import distribution

import pytest

from conftest import REPO_ROOT
from ros_harness import ros_env

PYTHON_PACKAGES = ["highway_sim", "ibrl_controller"]


def console_scripts(pkg: str) -> list[str]:
    dist = distribution(pkg.replace("_", "-"))
    return sorted(ep.name for ep in dist.entry_points if ep.group == "console_scripts")


def ros2_run_path(pkg: str, exe: str):
    """What `ros2 run pkg exe` executes."""
    from pathlib import Path

    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix(pkg)) / "lib" / pkg / exe


@pytest.mark.parametrize("pkg", [*PYTHON_PACKAGES, "ibrl_msgs"])
def test_package_manifest_is_format_3_and_indexed(pkg):
    from ament_index_python.packages import get_package_share_directory

    root = ET.parse(REPO_ROOT / "src" / pkg / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert (REPO_ROOT / "src" / pkg / "README.md").is_file()
    share = get_package_share_directory(pkg)
    assert (ET.parse(f"{share}/package.xml").getroot().findtext("name")) == pkg


@pytest.mark.parametrize("pkg", PYTHON_PACKAGES)
def test_ament_python_layout(pkg):
    src = REPO_ROOT / "src" / pkg
    assert (src / "resource" / pkg).is_file()
    cfg = (src / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{pkg}" in cfg
    assert f"install_scripts=$base/lib/{pkg}" in cfg
    assert console_scripts(pkg), f"{pkg} declares no console entry points"


@pytest.mark.ros  # starts each ROS executable (with --help: no node)
@pytest.mark.parametrize("pkg,exe", [(p, e) for p in PYTHON_PACKAGES for e in console_scripts(p)])
def test_ros2_run_lookup_finds_and_starts_each_executable(pkg, exe):
    path = ros2_run_path(pkg, exe)
    assert path.is_file(), f"ros2 run {pkg} {exe}: {path} missing (run scripts/setup.sh)"
    proc = subprocess.run(
        [str(path), "--help"], env=ros_env(), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "usage" in (proc.stdout + proc.stderr).lower()
