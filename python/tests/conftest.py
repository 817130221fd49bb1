"""Fixtures of the package's tests: the `uvo` command line the functions are
checked against, a small network checkpoint, and random trajectories."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from support import REPO


def _uvo_binary():
    """UVO_BIN (python/test.sh sets it), else `uvo` on PATH, else a build in
    the repository's target folder."""
    if os.environ.get("UVO_BIN"):
        return Path(os.environ["UVO_BIN"])
    on_path = shutil.which("uvo")
    if on_path:
        return Path(on_path)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    for profile in ("debug", "release"):
        if (target / profile / "uvo").is_file():
            return target / profile / "uvo"
    return None


@pytest.fixture(scope="session")
def uvo_cli():
    """Runs `uvo ARGS...` and returns its stdout; a failure fails the test
    with uvo's stderr."""
    binary = _uvo_binary()
    if binary is None:
        pytest.fail("no uvo binary: build it (cargo build --bin uvo) or set UVO_BIN")

    def run(*args):
        done = subprocess.run(
            [str(binary), *map(str, args)], capture_output=True, text=True, cwd=REPO
        )
        if done.returncode != 0:
            pytest.fail(f"uvo {' '.join(map(str, args))} failed:\n{done.stderr}")
        return done.stdout

    return run


@pytest.fixture(scope="session")
def micro_checkpoint(tmp_path_factory, uvo_cli):
    """An untrained micro network (40x24 frames), as tests/applications/robot.rs makes one."""
    path = tmp_path_factory.mktemp("checkpoint") / "micro.safetensors"
    uvo_cli("init", "--preset", "micro", "--seed", "3", "--out", path)
    return path
