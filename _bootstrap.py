"""Import the repository root as the package ``structcolor`` (outside Blender).

Blender imports the extension as ``bl_ext.<repo>.structcolor``; the command
line and the tests import the same files as ``structcolor`` so that the
relative imports inside the package work unchanged.  Not part of the add-on.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def load() -> object:
    """Return the ``structcolor`` package, importing it from :data:`ROOT` once."""
    if "structcolor" in sys.modules:
        return sys.modules["structcolor"]
    spec = importlib.util.spec_from_file_location(
        "structcolor", ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["structcolor"] = module
    spec.loader.exec_module(module)
    return module
