"""Shared test fixtures. Motion-capture fixtures come from $AMPRL_FIXTURES (default ../shared/fixtures).

They are required, not optional: a missing folder fails the run with a message saying where it looked.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from amprl.character import load_character

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures")).resolve()

if not (FIXTURES / "deepmimic" / "motions").is_dir():
    raise pytest.UsageError(
        f"motion fixtures not found at {FIXTURES}; set AMPRL_FIXTURES to the shared/fixtures folder"
    )

DEEPMIMIC_CLIPS = sorted((FIXTURES / "deepmimic" / "motions").glob("humanoid3d_*.txt"))
POSELIB_CLIPS = sorted((FIXTURES / "amp_humanoid" / "motions").glob("*.npy"))
HUMANOID_CLIPS = DEEPMIMIC_CLIPS + POSELIB_CLIPS


@pytest.fixture(scope="session")  # (first: before the module-scoped Warp envs)
def needs_warp():
    """For the env.backend=warp tests: a missing MuJoCo Warp fails them with the step to take (nothing is skipped)."""
    try:
        import mujoco_warp  # noqa: F401
    except ImportError:
        pytest.fail("MuJoCo Warp is not installed: pip install -e '.[test,warp]' (make test does)")


@pytest.fixture(scope="session")
def fixtures() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def character():
    return load_character()


def clip_id(p: Path) -> str:
    return p.name
