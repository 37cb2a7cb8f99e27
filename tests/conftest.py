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


@pytest.fixture()
def cli(capfd: pytest.CaptureFixture[str]):
    """The command line in-process: ``cli("info", path, "--json")`` runs ``structcolor.cli.main`` and
    returns a ``subprocess.CompletedProcess`` (returncode, stdout, stderr) as the ``structcolor`` script would.

    ``capfd`` reads file descriptors 1 and 2 as well as Python's streams, so what a C library
    prints counts as it would in a subprocess.  A few tests keep the real script
    (tests/test_cli.py: the entry point and its exit codes).
    """
    import logging
    import subprocess

    from structcolor.cli import main

    def run(*args: object) -> subprocess.CompletedProcess:
        argv = [str(a) for a in args]
        root = logging.getLogger()
        handlers = root.handlers[:]
        root.handlers.clear()  # pytest's log capture off: a library's log line reaches stderr, as in the script
        try:
            capfd.readouterr()
            rc = main(argv)
            out, err = capfd.readouterr()
        finally:
            root.handlers[:] = handlers
        return subprocess.CompletedProcess(["structcolor", *argv], rc, out, err)

    return run


#: The egg-sac build every shader and render test shares (the paper's preset band).
EGG_BAND = dict(period_mean_m=230e-9, period_std_m=72e-9)


@pytest.fixture(scope="session")
def egg_1536():
    """The default synthetic egg-sac scan (1536², 72 µm), generated once per session; read-only."""
    from structcolor.precompute.synthetic import egg_sac_like

    hf = egg_sac_like()
    hf.heights_m.setflags(write=False)
    return hf


@pytest.fixture(scope="session")
def egg_1536_tables(egg_1536, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Tables of :func:`egg_1536` with the default parameters, built and written once per session.

    test_shader and test_render read this folder; no test may write into it.
    """
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.tables import build_tables, write_tables

    d = tmp_path_factory.mktemp("egg1536") / "tables"
    write_tables(build_tables(egg_1536, BuildParams(**EGG_BAND)), d)
    return d
