"""Shared test set-up: import the repository as the package ``structcolor``."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

AFM_DIR = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm"))


@pytest.fixture(scope="session")
def afm_dir() -> Path:
    """Folder of real instrument files (../shared/afm); tests skip without it."""
    if not AFM_DIR.is_dir():
        pytest.skip(f"no AFM sample folder at {AFM_DIR}")
    return AFM_DIR
