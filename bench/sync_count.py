"""How many times the lights are synced for one scripted render (``structcolor render``), handlers registered.

    .venv/bin/python bench/sync_count.py

Counts calls of the light sync (its module attribute, so the render_pre
handler's call counts too) during ``render_cli.main`` on a tiny table folder.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

from structcolor.addon import material, render_cli  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

try:
    from structcolor.addon import lights as owner  # the sync lives in lights.py (issue 16)
    if not hasattr(owner, "sync_lights"):
        raise ImportError
except ImportError:
    owner = material

with tempfile.TemporaryDirectory() as tmp:
    d = Path(tmp) / "tables"
    hf = egg_sac_like(size_px=128, extent_m=10e-6)
    write_tables(build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=32,
                                              direct_resolution=32)), d)
    calls = []
    real = owner.sync_lights
    owner.sync_lights = lambda *a, **k: calls.append(1) or real(*a, **k)
    material.register_handlers()
    rc = render_cli.main([str(d), "-o", str(Path(tmp) / "r.exr"), "--base-alpha", "0", "--sun", "45,0,3", "--mode", "direct",
                          "--samples", "1", "--resolution", "4x4"])
    material.unregister_handlers()
    print(f"light syncs per render: {len(calls)} (exit {rc}; sync in {owner.__name__})")
