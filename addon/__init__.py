# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender side of structcolor: properties, operators, panels, material wiring.

Thin by design: physics lives in ``..precompute``; this package calls it and
wires nodes.  ``classes`` is registered and unregistered symmetrically; the
settings (``scene.structcolor``) and the preview collection come first and go
last.
"""

from __future__ import annotations

import warnings

#: colour-science warns that its optional SciPy / Matplotlib features are missing (Blender ships
#: neither); structcolor uses none of them, so the artist is not shown those lines.
QUIET_WARNINGS = r'.*"(SciPy|Matplotlib|NetworkX|Imageio|OpenImageIO|Pandas|TQDM|Trimesh)" related API features'
warnings.filterwarnings("ignore", message=QUIET_WARNINGS)

from . import operators, panels, portable, presets, previews, properties  # noqa: F401  (presets: imported for users)

classes: tuple = operators.classes + panels.classes

_registered = False


def _material_handlers(on: bool) -> None:
    """Light-sync handlers of :mod:`.material` (when that module provides them)."""
    try:
        from . import material
    except ImportError:
        return
    fn = getattr(material, "register_handlers" if on else "unregister_handlers", None)
    if fn is not None:
        fn()


def register() -> None:
    """Register settings, previews, operators and panels (idempotent)."""
    global _registered
    import bpy

    if _registered:
        return
    properties.register()
    previews.register()
    for cls in classes:
        bpy.utils.register_class(cls)
    _material_handlers(True)
    portable.register_handlers()
    _registered = True


def unregister() -> None:
    """Undo :func:`register` in reverse order, cancelling a running table build."""
    global _registered
    import bpy

    if not _registered:
        return
    job = operators._active_job
    if job is not None:
        job.cancel()
        operators._active_job = None
    portable.unregister_handlers()
    _material_handlers(False)
    from . import linking

    linking.restore_all()  # give the user's light linking back exactly (issue 14)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    previews.unregister()
    properties.unregister()
    _registered = False
