#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the structcolor extension zips, one per platform: fetch the wheels, then Blender's own build + validate.

Usage::

    .venv/bin/python build_extension.py [--output-dir dist] [--offline]

1. The wheels named in ``blender_manifest.toml`` are downloaded into
   ``wheels/`` with ``pip download --only-binary=:all: --no-deps`` for
   CPython 3.13, each binary wheel for the platform its file name names
   (linux-x64, windows-x64, macos-arm64, macos-x64; skipped for wheels
   already there).
2. ``blender_ext.py`` (Blender's extension CLI, found inside the installed
   ``bpy`` package) builds ``dist/structcolor-<version>-<platform>.zip``
   with ``--split-platforms`` (each zip holds the pure-Python wheels and
   its own platform's binary wheels) and validates every zip.

Not part of the add-on (excluded from the zip).  Exit status 0 on success;
2 when a wheel is missing and cannot be downloaded (e.g. no network).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent
PYTHON_VERSION = "3.13"
#: Blender platform → the pip ``--platform`` tags whose wheels run there.
PIP_PLATFORMS: dict[str, tuple[str, ...]] = {
    "linux-x64": ("manylinux_2_17_x86_64", "manylinux2014_x86_64", "manylinux_2_28_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64", "macosx_14_0_arm64"),
    "macos-x64": ("macosx_10_13_x86_64", "macosx_10_15_x86_64", "macosx_11_0_x86_64", "macosx_12_0_x86_64"),
}

#: Wheel file name → the pip requirement that produces it.
_WHEEL_NAME = re.compile(r"^(?P<dist>[A-Za-z0-9_.]+)-(?P<version>[^-]+)-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl$")


def wheel_platform(path: str | Path) -> str | None:
    """The Blender platform a wheel file name is built for; None for a pure (any) wheel."""
    m = _WHEEL_NAME.match(Path(path).name)
    if m is None:
        raise SystemExit(f"build_extension: '{path}' is not a wheel file name")
    tags = m["plat"].split(".")
    if tags == ["any"]:
        return None
    for platform, pip_tags in PIP_PLATFORMS.items():
        if any(t in pip_tags for t in tags):
            return platform
    raise SystemExit(f"build_extension: wheel '{Path(path).name}' is for no platform of {', '.join(PIP_PLATFORMS)}")


def wheels_by_platform(wheels: list[str]) -> dict[str, list[str]]:
    """``{blender platform: [wheel file names]}``: what each platform's zip must hold."""
    pure = [Path(w).name for w in wheels if wheel_platform(w) is None]
    return {p: pure + [Path(w).name for w in wheels if wheel_platform(w) == p] for p in PIP_PLATFORMS}


def manifest() -> dict:
    """The parsed ``blender_manifest.toml``."""
    with open(ROOT / "blender_manifest.toml", "rb") as f:
        return tomllib.load(f)


def wheel_requirements(wheels: list[str]) -> dict[Path, str]:
    """``{wheel path: "dist==version"}`` for the manifest's ``wheels`` entries."""
    out: dict[Path, str] = {}
    for entry in wheels:
        path = (ROOT / entry).resolve()
        m = _WHEEL_NAME.match(path.name)
        if m is None:
            raise SystemExit(f"build_extension: '{entry}' is not a wheel file name")
        out[path] = f"{m['dist'].replace('_', '-')}=={m['version']}"
    return out


def fetch_wheels(wheels: list[str], offline: bool = False) -> list[Path]:
    """Download the wheels that are missing; return the ones still missing afterwards."""
    reqs = wheel_requirements(wheels)
    missing = {p: r for p, r in reqs.items() if not p.is_file()}
    if missing and not offline:
        groups: dict[str | None, dict[Path, str]] = {}
        for p, r in missing.items():
            groups.setdefault(wheel_platform(p), {})[p] = r
        for platform, group in groups.items():
            dest = next(iter(group)).parent
            dest.mkdir(parents=True, exist_ok=True)
            tags = PIP_PLATFORMS[platform] if platform else PIP_PLATFORMS["linux-x64"]
            cmd = [
                sys.executable, "-m", "pip", "download", "--only-binary=:all:", "--no-deps",
                "--python-version", PYTHON_VERSION, "--implementation", "cp", "--abi", "cp313",
                *[a for t in tags for a in ("--platform", t)],
                "-d", str(dest), *group.values(),
            ]
            print("build_extension:", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=False)
    still = [p for p in reqs if not p.is_file()]
    for p in still:
        print(f"build_extension: missing wheel {p.relative_to(ROOT)} ({reqs[p]}); "
              "check the network or the file name in blender_manifest.toml", file=sys.stderr)
    return still


def blender_ext() -> Path:
    """Path of Blender's ``blender_ext.py`` inside the installed ``bpy`` package."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    roots = []
    if spec is not None and spec.submodule_search_locations:
        roots += [Path(p) for p in spec.submodule_search_locations]
    roots.append(ROOT / ".venv")
    for root in roots:
        found = sorted(root.glob("**/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[0]
    raise SystemExit("build_extension: no blender_ext.py found; install bpy into .venv (make venv)")


def build(output_dir: Path, offline: bool = False) -> list[Path]:
    """Fetch wheels, build and validate one zip per platform; return their paths."""
    m = manifest()
    wheels = list(m.get("wheels", []))
    if fetch_wheels(wheels, offline=offline):
        raise SystemExit(2)
    platforms = list(m.get("platforms", []))
    unknown = sorted(set(platforms) - set(PIP_PLATFORMS))
    if unknown:
        raise SystemExit(f"build_extension: platforms {unknown} have no wheel tags here")
    per_platform = wheels_by_platform(wheels)
    for platform in platforms:
        have = {wheel_requirements([w])[(ROOT / w).resolve()].split("==")[0] for w in wheels
                if Path(w).name in per_platform[platform]}
        want = {wheel_requirements([w])[(ROOT / w).resolve()].split("==")[0] for w in wheels}
        if have != want:
            raise SystemExit(f"build_extension: {platform} lacks wheels for {', '.join(sorted(want - have))}")
    tool = blender_ext()
    output_dir.mkdir(parents=True, exist_ok=True)
    for old in output_dir.glob(f"{m['id']}-{m['version']}*.zip"):
        old.unlink()
    subprocess.run([sys.executable, str(tool), "validate", str(ROOT)], check=True)
    subprocess.run(
        [sys.executable, str(tool), "build", "--source-dir", str(ROOT), "--output-dir", str(output_dir),
         "--split-platforms"],
        check=True,
    )
    out = sorted(output_dir.glob(f"{m['id']}-{m['version']}-*.zip"))
    if len(out) != len(platforms):
        raise SystemExit(f"build_extension: expected {len(platforms)} zips, got {[p.name for p in out]}")
    for z in out:
        subprocess.run([sys.executable, str(tool), "validate", str(z)], check=True)
        print(f"build_extension: {z}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--output-dir", type=Path, default=ROOT / "dist", help="where the zip goes (default: dist/)")
    ap.add_argument("--offline", action="store_true", help="do not download; use the wheels already in wheels/")
    args = ap.parse_args(argv)
    build(args.output_dir.resolve(), offline=args.offline)
    return 0


if __name__ == "__main__":
    sys.exit(main())
