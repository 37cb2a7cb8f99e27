"""Each table-shaping parameter is described once (precompute.params.PARAMS) and every front end reads it.

The command line's options and help, the add-on's settings (label, tooltip,
limits, default), its egg-sac presets and the rebuild line
(``params.cli_options``) are checked against that one description, and the
description against what the CLI parses back.
"""

from __future__ import annotations

import math
import pytest

from structcolor.cli import build_params_from_args, main, make_parser
from structcolor.precompute.limits import LIMITS
from structcolor.precompute.params import EGG_SAC_IN_WATER, PARAMS, BuildParams, cli_options

ROUND_TRIP = {
    "egg sac": EGG_SAC_IN_WATER,
    "everything else": BuildParams(
        period_mean_m=1.2e-6, period_std_m=0.1e-6, filter="butterworth", layers_sigma_per_um=0.0,
        coherence_fwhm_m=math.inf, medium_ior=1.0, material_ior=1.7, resolution=256, units="physical",
        model="paper", period_scale_max=3.0, remove_lines=True, level=False),
    "detected period, water index as a number": BuildParams(medium_ior=1.45, coherence_fwhm_m=12.5e-6),
}


@pytest.mark.parametrize("params", ROUND_TRIP.values(), ids=ROUND_TRIP)
def test_the_rebuild_options_parse_back_to_the_same_params(params):
    """``structcolor build -o DIR`` + cli_options(manifest params) builds with exactly the params recorded."""
    for explicit in (False, True):  # the material's rebuild line spells every option (explicit)
        argv = ["build", "-o", "tables", *cli_options(params.to_json(), explicit=explicit)]
        assert build_params_from_args(make_parser().parse_args(argv)) == params, explicit


def test_build_help_is_the_description(capsys):
    assert main(["build", "-h"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for p in PARAMS.values():
        if p.flag is None:
            continue
        assert p.flag in text
        assert " ".join(p.description.split())[:40] in text, p.field
        if p.limits is not None and not p.choices:
            assert p.limits.text() in text, p.field


def test_render_and_demo_are_argparse_verbs(capsys):
    """Their options come from the one parser: ``structcolor render -h`` needs no Blender to list them."""
    assert main(["render", "-h"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: structcolor render") and "--point-at-camera" in out and "--model" in out
    assert main(["demo", "-h"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: structcolor demo") and "--samples" in out


def test_every_limit_named_is_a_limit():
    for field, p in PARAMS.items():
        assert field in {f for f in BuildParams.__dataclass_fields__}
        if p.limits is not None:
            assert p.limits is LIMITS[field]


def _registered():
    bpy = pytest.importorskip("bpy")
    from structcolor.addon import properties

    if not hasattr(bpy.types.Scene, "structcolor"):
        properties.register()
    return properties.StructcolorSettings.bl_rna.properties


def test_panel_settings_read_the_description():
    props = _registered()
    for field, p in PARAMS.items():
        if p.prop is None:
            continue
        rna = props[p.prop]
        assert (rna.name, rna.description) == (p.label, p.description), field
        default = getattr(EGG_SAC_IN_WATER, field)
        if rna.type == "ENUM":
            assert rna.default == str(int(default) if field == "resolution" else default)
            continue
        assert rna.default == pytest.approx(p.to_panel(default), rel=1e-6), field
        assert rna.hard_max == pytest.approx(p.to_panel(p.limits.hi), rel=1e-6), field
        assert rna.hard_min == pytest.approx(0.0 if p.off is not None else p.to_panel(p.limits.lo), rel=1e-6), field


@pytest.mark.parametrize("name, n1", [("Egg Sac in Water", 1.33), ("Egg Sac in Air", 1.0)])
def test_egg_sac_presets_build_the_named_constant(name, n1):
    """The panel loaded with a preset builds EGG_SAC_IN_WATER exactly (in its medium): the CLI's cache key.

    Blender keeps float settings as float32 (0.41 → 0.4099999964…); the build reads them as typed.
    """
    bpy = pytest.importorskip("bpy")
    _registered()
    from structcolor.addon import presets, state

    settings = bpy.context.scene.structcolor
    with state.suspended():
        presets.load_preset(settings, name)
    assert settings.layers_sigma_per_um != 0.41  # float32: the check below is not trivially true
    assert state.build_params(settings) == EGG_SAC_IN_WATER.replace(medium_ior=n1)


def test_the_lobe_limit_is_the_shaders():
    """The lobe limit (CLI, panel, node sockets, apply_material) is the OSL's SC_MAX_LOBES and its sockets' max."""
    import re
    from pathlib import Path

    import structcolor

    src = (Path(structcolor.__file__).parent / "osl" / "structcolor.osl").read_text()
    most = LIMITS["lobes"].hi
    assert float(re.search(r"#define\s+SC_MAX_LOBES\s+(\d+)", src)[1]) == most
    for socket in ("Lobes", "LobesDiffuse"):
        decl = re.search(rf"int {socket} = \d+\s*\[\[[^\]]*int max = (\d+)", src)
        assert decl is not None and float(decl[1]) == most, socket
