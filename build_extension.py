#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the structcolor extension zip: fetch the wheels, then Blender's own build + validate.

Usage::

    .venv/bin/python build_extension.py [--output-dir dist] [--offline]

1. The wheels named in ``blender_manifest.toml`` are downloaded into
   ``wheels/`` with ``pip download --only-binary=:all: --no-deps`` for
   CPython 3.13 on manylinux x86_64 (skipped for wheels already there).
2. ``blender_ext.py`` (Blender's extension CLI, found inside the installed
   ``bpy`` package) builds ``dist/structcolor-<version>.zip`` and validates it.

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
PLATFORMS = ("manylinux_2_17_x86_64", "manylinux2014_x86_64", "manylinux_2_28_x86_64")

#: Wheel file name → the pip requirement that produces it.
_WHEEL_NAME = re.compile(r"^(?P<dist>[A-Za-z0-9_.]+)-(?P<version>[^-]+)-")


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
        dest = next(iter(missing)).parent
        dest.mkdir(parents=True, exist_ok=True)
        cmd = [
            sys.executable, "-m", "pip", "download", "--only-binary=:all:", "--no-deps",
            "--python-version", PYTHON_VERSION, "--implementation", "cp", "--abi", "cp313",
            *[a for p in PLATFORMS for a in ("--platform", p)],
            "-d", str(dest), *missing.values(),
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


def build(output_dir: Path, offline: bool = False) -> Path:
    """Fetch wheels, build and validate the zip; return its path."""
    m = manifest()
    if fetch_wheels(list(m.get("wheels", [])), offline=offline):
        raise SystemExit(2)
    tool = blender_ext()
    output_dir.mkdir(parents=True, exist_ok=True)
    out = output_dir / f"{m['id']}-{m['version']}.zip"
    subprocess.run([sys.executable, str(tool), "validate", str(ROOT)], check=True)
    subprocess.run(
        [sys.executable, str(tool), "build", "--source-dir", str(ROOT), "--output-filepath", str(out)],
        check=True,
    )
    subprocess.run([sys.executable, str(tool), "validate", str(out)], check=True)
    print(f"build_extension: {out}")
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
