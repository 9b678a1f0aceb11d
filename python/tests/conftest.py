"""Shared fixtures: the repository's paths and the `derlc` binary the Python
package is compared against."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def derlc() -> Path:
    """`target/release/derlc` (`make test-python` builds it), or $DERLC."""
    path = Path(os.environ.get("DERLC", ROOT / "target" / "release" / "derlc"))
    if not path.exists():
        subprocess.run(
            ["cargo", "build", "--release", "--workspace", "--bin", "derlc"], cwd=ROOT, check=True
        )
    return path


@pytest.fixture(scope="session")
def derl_bin() -> Path:
    """`target/release/derl`, the runtime's binary (`make test-python` builds
    it), or $DERL_BIN."""
    path = Path(os.environ.get("DERL_BIN", ROOT / "target" / "release" / "derl"))
    if not path.exists():
        subprocess.run(
            ["cargo", "build", "--release", "--workspace", "--bin", "derl"],
            cwd=ROOT,
            check=True,
        )
    return path
