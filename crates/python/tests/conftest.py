"""Shared fixtures: the repository root and the built `cpf-tracker` CLI.

The CLI is the reference the bindings are compared with. It is found at
$CPF_TRACKER_BIN, else in $CARGO_TARGET_DIR or the repository's target/
(release, then debug). Without it the comparison tests skip, unless
CPF_REQUIRE_CLI=1 (set by .ci/run), where they fail.
"""

import csv
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]


def _find_cli():
    env = os.environ.get("CPF_TRACKER_BIN")
    if env:
        return Path(env)
    roots = []
    if os.environ.get("CARGO_TARGET_DIR"):
        roots.append(Path(os.environ["CARGO_TARGET_DIR"]))
    roots.append(REPO / "target")
    for root in roots:
        for profile in ("release", "debug"):
            p = root / profile / "cpf-tracker"
            if p.is_file():
                return p
    return None


@pytest.fixture(scope="session")
def cli():
    """A function running the CLI with the given arguments (checked)."""
    path = _find_cli()
    if path is None or not path.is_file():
        msg = "the cpf-tracker binary was not found (set CPF_TRACKER_BIN, or build it with cargo)"
        if os.environ.get("CPF_REQUIRE_CLI") == "1":
            pytest.fail(msg)
        pytest.skip(msg)

    def run(*args):
        r = subprocess.run(
            [str(path), *map(str, args)], capture_output=True, text=True
        )
        if r.returncode != 0:
            raise AssertionError(f"cpf-tracker {' '.join(map(str, args))}: {r.stderr}")
        return r

    return run


def read_poses_csv(path):
    """The rows of a poses.csv, as dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def pose_fields(p):
    """One pose row formatted as the CLI's poses.csv prints it (NaN, a box
    not found yet, is an empty field there)."""
    return [("" if np.isnan(v) else f"{v:.6f}") for v in p[:3]] + [
        ("" if np.isnan(v) else f"{v:.7f}") for v in p[3:]
    ]


def cli_fields(row):
    """The pose columns of a poses.csv row."""
    return [row[k] for k in ("tx", "ty", "tz", "qx", "qy", "qz", "qw")]
