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

# Hypothesis draws the same examples on every run (CI must not go red on a new random draw);
# HYPOTHESIS_PROFILE=explore draws fresh ones when you go looking for cases.
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("ci", derandomize=True)
_hypothesis_settings.register_profile("explore", derandomize=False)
_hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

AFM_DIR = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm"))

# --- tiers: `make test` runs everything, `make test-fast` (-m "not slow") what is left here ----------
#: Whole modules in the slow tier: renders through Cycles, the bench scripts, packaging the extension.
SLOW_MODULES = frozenset({
    "test_area_lights.py", "test_artist.py", "test_bench.py", "test_extension.py", "test_look.py", "test_portable.py",
    "test_render.py", "test_render_tables.py",
    "test_shader.py", "test_shader_formulas.py", "test_shader_hard_cases.py", "test_shader_period_scale.py",
})
#: Single tests (node ids with or without parameters, or a class) that take a second or more on the
#: 2-core machine: full-size builds, subprocess matrices (kills, address-space limits), real-file sweeps.
SLOW_TESTS = frozenset({
    "test_addon.py::TestApply",  # each Apply builds tables through the operator (test_lights and TestRegister stay fast)
    "test_addon.py::TestPresets::test_builtin_presets_load",
    "test_addon.py::TestPresets::test_air_preset_says_what_the_medium_limits",
    "test_fuzz.py::TestFuzzFastTier",
    "test_fuzz.py::TestLimits::test_build_memory_estimate_bounds_the_measured_peak",
    "test_fuzz.py::test_two_builds_of_one_folder_at_once",
    "test_fuzz.py::test_subprocess_hostile_inputs_bounded",
    "test_fuzz.py::test_subprocess_build_refused_under_a_small_address_space",
    "test_fuzz.py::test_subprocess_nid_huge_group_count_reads_quickly",
    "test_lights.py::test_spot_is_a_point_light_times_blenders_cone",  # Cycles renders
    "test_manifest_schema.py::test_every_field_damaged_gives_one_line_or_the_same_result",  # 420 brdf runs
    "test_os_errors.py::test_file_size_limit_is_one_line_without_traceback",  # the script under RLIMIT_FSIZE
    "test_os_errors.py::test_render_memory_is_refused_up_front",  # the script under RLIMIT_AS
    "test_period_scale.py::test_period_scale_lobes_equal_rescaled_scan",
    "test_period_scale.py::test_cli_build_and_brdf_take_the_scale",
    "test_cli.py::test_user_errors_exit_2_with_one_line[args2-period-mean]",  # generates the default 1536² scan first
    "test_cli.py::test_build_is_cached",  # these three share a 256-texel build of the default scan
    "test_cli.py::test_brdf_json",
    "test_cli.py::test_slice_png",
    "test_physics.py::TestPaperClaims::test_minimum_incidence_in_water",
    "test_physics.py::test_directional_albedo_bounded_by_fresnel",
    "test_physics.py::test_furnace_needs_the_scatter_loss",  # these two share the furnace tables (512², 4 builds)
    "test_physics.py::test_relative_scale_is_capped_by_energy",
    "test_physics.py::test_reciprocity_on_egg_sac_tables",
    "test_table_io.py::test_kill_at_every_step_keeps_old_or_new_tables",
    "test_table_io.py::test_every_manifest_entry_damaged_gives_one_line_or_works",
    "test_table_io.py::test_concurrent_builds_of_one_folder_all_succeed",
    "test_tables.py::TestRelativeUnitsRule",
    "test_tables.py::TestReferenceValues::test_order_blur_converges_in_its_quadrature",
    "test_tables.py::TestWriteAndCache::test_killed_build_leaves_no_partial_folder",
    "test_tables.py::test_every_real_file_builds_finite_tables",
    "test_first_order.py::test_limit_brackets_rcwa",  # RCWA (grcwa) solves and 1024² grating builds
    "test_specular_loss.py::test_loss_matches_rcwa_zeroth_order_at_0_to_40_degrees",
    "test_band_power.py::test_default_layer_blur_matches_rcwa",
    "test_first_order.py::test_glossy_albedo_matches_a_fine_grid",  # 4 × 1.2M glossy evaluations
    "test_first_order.py::test_furnace_on_coarse_blocks_equals_the_full_sum",
})


#: What the tier hook saw before deselection: "stale" entries of SLOW_TESTS that named no test, "whole" (all of
#: tests/ collected), "slow" (the node ids marked slow).
TIER_STASH = pytest.StashKey[dict]()


@pytest.hookimpl(tryfirst=True)  # before -m deselects
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the slow tier (tests/test_tiers.py fails if an entry of SLOW_TESTS names no test)."""
    used, slow = set(), set()
    for item in items:
        full = item.nodeid.rsplit("/", 1)[-1]
        rel = full.split("[", 1)[0]
        module = rel.split("::", 1)[0]
        hits = {p for p in SLOW_TESTS if full == p or rel == p or rel.startswith(p + "::")}
        used |= hits
        if module in SLOW_MODULES or hits:
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("slow"):
            slow.add(item.nodeid)
    whole = all("::" not in a and Path(a).resolve() == Path(__file__).parent for a in config.args)
    config.stash[TIER_STASH] = {"stale": sorted(SLOW_TESTS - used), "whole": whole, "slow": slow}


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
    write_tables(build_tables(egg_1536, BuildParams(**EGG_BAND, medium_ior=1.33)), d)
    return d


@pytest.fixture(scope="session")
def small_egg_tables(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Tables of a small egg-sac scan (128², 10 µm; 32-texel tables), built once per session; read-only.

    test_lights and test_band_extent read this folder (copy it before changing anything).
    """
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import egg_sac_like
    from structcolor.precompute.tables import build_tables, write_tables

    d = tmp_path_factory.mktemp("small_egg") / "tables"
    hf = egg_sac_like(size_px=128, extent_m=10e-6)
    write_tables(build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=32,
                                              direct_resolution=32)), d)
    return d
