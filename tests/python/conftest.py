"""Shared fixtures of the Python package's tests.

The tests compare the package with the CLI binary of the same checkout:
``PUMA_MPC_CLI`` names it (``.ci/run`` sets it), else
``target/release/puma-mpc`` (built by ``cargo test --release`` or
``cargo build --release``). Reference data come from ``tests/fixtures/``
only.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures"


def cli_path() -> Path:
    given = os.environ.get("PUMA_MPC_CLI")
    path = Path(given) if given else REPO / "target" / "release" / "puma-mpc"
    if not path.is_file():
        pytest.fail(
            f"the CLI binary {path} is missing: build it with "
            "`cargo build --release` or name it in PUMA_MPC_CLI"
        )
    return path


@pytest.fixture(scope="session")
def cli():
    """Runs ``puma-mpc ARGS`` in the repository; gives the CompletedProcess."""
    binary = cli_path()

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
        done = subprocess.run(
            [str(binary), *map(str, args)],
            cwd=REPO,
            capture_output=True,
            text=True,
        )
        if check and done.returncode != 0:
            raise AssertionError(
                f"puma-mpc {' '.join(map(str, args))} exited {done.returncode}:\n{done.stderr}"
            )
        return done

    return run


@pytest.fixture(autouse=True)
def _in_repo(monkeypatch):
    """Relative paths (data/steps.csv, the configuration's defaults) mean
    what they mean to the CLI run from the repository."""
    monkeypatch.chdir(REPO)


def cli_error(done: subprocess.CompletedProcess) -> str:
    """The one-line message of a failed CLI run (without ``error: ``)."""
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("error: "), done.stderr
    return lines[0][len("error: "):]


def read_trajectory(path: Path) -> tuple[list[str], list[list[str]]]:
    """trajectory.csv as its header and rows of text fields."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def read_json(path: Path):
    with open(path) as f:
        return json.load(f)


def bits(a) -> np.ndarray:
    """The IEEE-754 bits of a float array, for bit-for-bit comparison."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)
