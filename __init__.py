# SPDX-License-Identifier: GPL-3.0-or-later
"""structcolor: structural colour from AFM scans, rendered in Cycles.

The root of the repository is the Blender extension package.  This file only
hands ``register``/``unregister`` on to :mod:`.addon`; importing it pulls in
no Blender module, so ``precompute`` stays usable without Blender.
"""


def register() -> None:
    from .addon import register as _register

    _register()


def unregister() -> None:
    from .addon import unregister as _unregister

    _unregister()
