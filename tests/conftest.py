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


@pytest.fixture()
def user_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The add-on's tables and presets in a temporary user folder, shared by the session (cache hits across tests).

    Add-on test modules use it for every test with ``pytestmark = pytest.mark.usefixtures("user_dir")``.
    """
    from structcolor.addon import jobs

    root = tmp_path_factory.getbasetemp() / "structcolor-user"
    monkeypatch.setenv(jobs.ENV_USER_DIR, str(root))
    return root
