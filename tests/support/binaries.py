"""The programs the tests drive: the workspace's binaries, built in
release under target/ or where $SITL_BIN, $MISSION_BIN, $BRIDGE_BIN and
$AUTOPILOT_BIN say (tests/run-all.sh sets them), and MAVProxy's script.
A missing one fails the test with how to build or install it."""
import os
import shutil
import sys
from pathlib import Path

import pytest

from support import ROOT


def _built(env: str, name: str, package: str) -> Path:
    path = Path(os.environ.get(env, ROOT / "target" / "release" / name))
    if not path.exists():
        pytest.fail(f"{name} binary not found at {path}: build it "
                    f"(cargo build --release -p {package}) or set {env}")
    return path


def sitl_bin() -> Path:
    return _built("SITL_BIN", "sitl", "sitl")


def mission_bin() -> Path:
    return _built("MISSION_BIN", "mission", "mission")


def bridge_bin() -> Path:
    return _built("BRIDGE_BIN", "gcs-bridge", "gcs-bridge")


def autopilot_bin() -> Path:
    return _built("AUTOPILOT_BIN", "autopilot", "boat")


def mavproxy_bin() -> str:
    """mavproxy.py beside this Python (the venv's), or on PATH."""
    here = Path(sys.executable).parent / "mavproxy.py"
    found = str(here) if here.exists() else shutil.which("mavproxy.py")
    if not found:
        pytest.fail("mavproxy.py not found: pip install --no-deps MAVProxy (see tests/run-all.sh)")
    return found
