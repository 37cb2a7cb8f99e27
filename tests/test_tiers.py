"""The test tiers (tests/conftest.py): every entry of the slow list names a test, and the fast tier is not empty."""

from __future__ import annotations

import pytest

import conftest


def test_slow_list_names_existing_tests(request):
    seen = request.config.stash[conftest.TIER_STASH]
    if not seen["whole"]:
        pytest.skip("a partial run: entries in other modules are not collected")
    assert not seen["stale"], f"tests/conftest.py SLOW_TESTS names no test (renamed or removed?): {seen['stale']}"


def test_slow_marks_are_applied(request):
    """The hook marks what the lists name, and only that: this test is fast, the bench scripts' tests slow."""
    seen = request.config.stash[conftest.TIER_STASH]
    assert request.node.nodeid not in seen["slow"]
    if seen["whole"]:
        assert any("test_bench.py::" in n for n in seen["slow"])
        assert any("test_physics.py::test_directional_albedo_bounded_by_fresnel[" in n for n in seen["slow"])
