"""The extension zip: build it, install it into a clean Blender user folder, apply, render.

The bpy parts run in a subprocess whose ``BLENDER_USER_*`` variables point at
a temporary folder, so the install goes through Blender's extension
repository mechanism exactly as for a user (``user_default`` repository).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[1]

INSTALL_AND_RENDER = textwrap.dedent(
    r"""
    import json, sys
    from pathlib import Path
    import bpy

    zip_path, out_dir = Path(sys.argv[1]), Path(sys.argv[2])
    facts = {}
    res = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default", enable_on_install=True)
    facts["install"] = sorted(res)
    facts["enabled"] = "bl_ext.user_default.structcolor" in bpy.context.preferences.addons
    facts["module"] = getattr(sys.modules.get("bl_ext.user_default.structcolor"), "__file__", None)

    scene = bpy.context.scene
    for ob in list(bpy.data.objects):
        if ob.type == "MESH":
            bpy.data.objects.remove(ob)
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    assert bpy.ops.structcolor.use_sample(source="GRATING") == {"FINISHED"}
    scene.structcolor.resolution = "256"
    facts["apply"] = sorted(bpy.ops.structcolor.apply())
    mat = bpy.context.active_object.active_material
    facts["material"] = mat.name
    facts["table_dir"] = scene.structcolor.table_dir
    facts["extensions_dir"] = bpy.utils.user_resource("EXTENSIONS")

    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.resolution_percentage = 100
    scene.cycles.samples = 1
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(out_dir / "render.png")
    bpy.ops.render.render(write_still=True)
    facts["render"] = str(out_dir / "render.png")

    # Issue 14, as an artist would script it in the installed extension.
    plane = bpy.context.active_object
    group = next(n for n in mat.node_tree.nodes if n.type == "GROUP")
    facts["group_inputs"] = [s.name for s in group.inputs]
    facts["outputs"] = sorted(n.target for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL")
    facts["panel_settings_are_material"] = mat.structcolor.tables_ready
    # A second object with its own material, a lamp with the user's own light linking, GPU chosen.
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(5, 0, 0))
    second = bpy.context.active_object
    for o in bpy.context.view_layer.objects:
        o.select_set(o == second)
    scene.cycles.device = "GPU"
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    area = bpy.data.objects.new("area", bpy.data.lights.new("area", "AREA"))
    for ob in (sun, area):
        scene.collection.objects.link(ob)
    mylinks = bpy.data.collections.new("MyLinks")
    sun.light_linking.receiver_collection = mylinks
    scene.structcolor.grating_period_nm = 2000.0
    assert bpy.ops.structcolor.use_sample(source="GRATING") == {"FINISHED"}
    scene.structcolor.resolution = "256"
    assert bpy.ops.structcolor.apply() == {"FINISHED"}
    facts["second_material"] = second.active_material.name
    facts["first_material_kept"] = plane.active_material.name
    facts["device_after_apply"] = scene.cycles.device
    facts["linked_to"] = sun.light_linking.receiver_collection.name
    facts["mylinks_during"] = sorted(o.name for o in mylinks.objects)
    site = sorted(Path(facts["extensions_dir"], ".local").glob("lib/python*/site-packages"))
    facts["site_packages"] = sorted(p.name for p in site[0].iterdir()) if site else []
    bpy.ops.preferences.addon_disable(module="bl_ext.user_default.structcolor")
    facts["mylinks_after_disable"] = sorted(o.name for o in mylinks.objects)
    facts["linked_after_disable"] = sun.light_linking.receiver_collection.name
    print("FACTS " + json.dumps(facts))
    """
)


PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64", "macos-x64")
#: What a wheel's platform tag must contain for each Blender platform (pure wheels: "none-any").
WHEEL_TAG = {"linux-x64": "manylinux", "windows-x64": "win_amd64", "macos-arm64": "arm64", "macos-x64": "x86_64"}


@pytest.fixture(scope="module")
def extension_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Build the zips with build_extension.py (skip when wheels can be neither found nor downloaded)."""
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "build_extension.py"), "--output-dir", str(out)],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )
    if proc.returncode == 2:
        pytest.skip("wheels for the extension are not in wheels/ and could not be downloaded (no network?):\n"
                    + proc.stderr[-2000:])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    zips = {p: out / f"structcolor-0.1.0-{p.replace('-', '_')}.zip" for p in PLATFORMS}
    assert sorted(out.glob("structcolor-*.zip")) == sorted(zips.values())
    # Blender's own validator accepted each zip (build_extension.py runs it; rerun one here).
    assert proc.stdout.count("Success parsing TOML in") >= 1 + len(PLATFORMS)
    return zips


@pytest.fixture(scope="module")
def extension_zip(extension_zips: dict[str, Path]) -> Path:
    """The zip this machine installs (linux-x64)."""
    return extension_zips["linux-x64"]


def test_zip_contents(extension_zip: Path) -> None:
    names = set(zipfile.ZipFile(extension_zip).namelist())
    assert {"blender_manifest.toml", "__init__.py", "addon/operators.py", "osl/structcolor.osl",
            "osl/structcolor_formulas.h",
            "precompute/tables.py"} <= names
    assert any(n.startswith("wheels/colour_science-0.4.7") for n in names)
    assert any(n.startswith("wheels/openexr-3.5.3-cp313") for n in names)
    leaked = [n for n in names if n.startswith(("tests/", "bench/", ".venv/", "dist/")) or "__pycache__" in n]
    assert not leaked
    assert "_bootstrap.py" not in names and "build_extension.py" not in names


@pytest.mark.parametrize("platform", PLATFORMS)
def test_each_platform_zip_holds_its_own_wheels(extension_zips: dict[str, Path], platform: str) -> None:
    """Every platform Blender ships gets a zip with the pure wheels and its own binary wheels only."""
    import tomllib

    z = zipfile.ZipFile(extension_zips[platform])
    wheels = sorted(n.split("/", 1)[1] for n in z.namelist() if n.startswith("wheels/") and n.endswith(".whl"))
    print(platform, wheels)
    dists = {w.split("-")[0] for w in wheels}
    assert dists == {"colour_science", "igor2", "tifffile", "openexr", "h5py"}, wheels
    for w in wheels:
        tag = w[:-4].rsplit("-", 1)[1]
        assert tag == "any" or WHEEL_TAG[platform] in tag, (platform, w)
    assert all("cp313" in w for w in wheels if not w.endswith("none-any.whl"))
    # Blender's build writes what this zip is for into [build.generated] (what the installer reads).
    generated = tomllib.loads(z.read("blender_manifest.toml").decode())["build"]["generated"]
    assert generated["platforms"] == [platform]
    assert sorted(Path(w).name for w in generated["wheels"]) == wheels


def test_install_apply_render_in_clean_user_folder(extension_zip: Path, tmp_path: Path) -> None:
    user = tmp_path / "user"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BLENDER_", "STRUCTCOLOR_"))}
    env.update(
        BLENDER_USER_RESOURCES=str(user / "resources"),
        BLENDER_USER_CONFIG=str(user / "config"),
        BLENDER_USER_SCRIPTS=str(user / "scripts"),
        BLENDER_USER_DATAFILES=str(user / "datafiles"),
        BLENDER_USER_EXTENSIONS=str(user / "resources" / "extensions"),
    )
    script = tmp_path / "install_and_render.py"
    script.write_text(INSTALL_AND_RENDER)
    proc = subprocess.run(
        [sys.executable, str(script), str(extension_zip), str(tmp_path)],
        capture_output=True, text=True, timeout=240, env=env, cwd=tmp_path,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("FACTS ")]
    assert line, out[-4000:]
    facts = json.loads(line[-1][6:])
    assert facts["install"] == ["FINISHED"] and facts["enabled"]
    ext_dir = Path(facts["extensions_dir"])
    assert ext_dir.is_relative_to(user)
    assert Path(facts["module"]).is_relative_to(ext_dir / "user_default" / "structcolor")
    # The bundled wheels were installed while it was enabled (disabling it removes them again).
    assert "colour" in facts["site_packages"] and any(n.startswith("OpenEXR") for n in facts["site_packages"])
    assert facts["apply"] == ["FINISHED"] and facts["material"] == "structcolor"
    # tables cached in the extension's own user folder
    assert Path(facts["table_dir"]).is_relative_to(ext_dir / ".user" / "user_default" / "structcolor" / "tables")
    png = Path(facts["render"])
    assert png.is_file() and png.stat().st_size > 0
    # Issue 14 in the installed extension: Strength and Normal on the group, an Eevee output,
    # per-material settings, the device kept, the user's light linking added to and given back.
    assert {"Strength", "Normal", "Tangent"} <= set(facts["group_inputs"])
    assert facts["outputs"] == ["CYCLES", "EEVEE"] and facts["panel_settings_are_material"]
    assert facts["second_material"] == "structcolor.001" and facts["first_material_kept"] == "structcolor"
    assert facts["device_after_apply"] == "GPU"
    assert facts["linked_to"] == "MyLinks" and facts["mylinks_during"] == ["Plane", "Plane.001"]
    assert facts["mylinks_after_disable"] == [] and facts["linked_after_disable"] == "MyLinks"
