# SPDX-License-Identifier: GPL-3.0-or-later
"""Presets: named sets of panel values, built-in and user-saved (JSON).

A preset is a dict of :class:`~.properties.StructcolorSettings` property
names to values.  ``source_if_empty`` is special: the source to switch to
only when no scan is loaded (so an egg-sac preset keeps the user's own scan).
User presets are JSON files in the extension's user folder ``presets/``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from ..precompute.errors import UserError
from ..precompute.params import EGG_SAC_IN_WATER, MEDIA
from .state import settings_values

__all__ = ["BUILTIN", "PRESET_KEYS", "list_presets", "load_preset", "preset_values", "save_preset", "user_dir"]

#: The panel fields of the egg-sac presets (the medium is each preset's own).
_EGG_SAC_FIELDS = ("period_mean_m", "period_std_m", "filter", "layers_sigma_per_um", "coherence_fwhm_m",
                   "glossy_exponent", "material_ior")
_EGG_SAC = {
    "use_detected_period": False,
    **settings_values(EGG_SAC_IN_WATER, _EGG_SAC_FIELDS),
    "source_if_empty": "EGG_SAC",
}
_E = EGG_SAC_IN_WATER

#: Built-in presets: name → (description, values).
BUILTIN: dict[str, tuple[str, dict[str, object]]] = {
    "Egg Sac in Water": (
        f"Egg sac under water (the paper's set-up): μ {_E.period_mean_m * 1e9:g} nm, σ {_E.period_std_m * 1e9:g} nm, "
        f"{_E.filter} filter, σₘ {_E.layers_sigma_per_um:g}, Blinn–Phong {_E.glossy_exponent:g}, n₁ {_E.medium_ior:g}",
        {**_EGG_SAC, **settings_values(EGG_SAC_IN_WATER, ("medium_ior",))},
    ),
    "Egg Sac in Air": (
        f"The same egg sac in air (n₁ 1.0): the ~{_E.period_mean_m * 1e9:g} nm folds diffract only λ below ~600 nm, "
        "and only from oblique light (the panel says what the medium lets through)",
        {**_EGG_SAC, **settings_values(EGG_SAC_IN_WATER.replace(medium_ior=MEDIA["air"]), ("medium_ior",))},
    ),
    "Plain Grating": (
        "A 1 µm sinusoidal grating in air: sharp rainbow orders (detected period, Gaussian filter, no layer blur)",
        {
            "source": "GRATING",
            "grating_period_nm": 1000.0,
            "use_detected_period": True,
            "filter": "gaussian",
            "layers_sigma_per_um": 0.0,
            "coherence_um": 65.0,
            "medium": "AIR",
            "material_ior": 1.5,
            "glossy_exponent": 500.0,
        },
    ),
}

#: Settings a preset may hold (what :func:`preset_values` saves).
PRESET_KEYS = (
    "use_detected_period",
    "period_mean_nm",
    "period_std_nm",
    "filter",
    "coherence_um",
    "layers_sigma_per_um",
    "medium",
    "medium_ior_custom",
    "material_ior",
    "glossy_exponent",
    "units",
    "lobes",
    "lobes_diffuse",
    "spectral_mode",
    "direct_step_nm",
    "resolution",
)


def user_dir() -> Path:
    """Folder of the user's presets (created)."""
    from .jobs import user_folder

    return user_folder("presets")


def _file_name(name: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", name.strip()).strip("._")
    if not slug:
        raise UserError(f"preset name '{name}' has no letters or digits; pick another")
    return slug + ".json"


def list_presets() -> list[tuple[str, str, bool]]:
    """``(name, description, is_builtin)`` of every preset, built-in first."""
    out = [(n, d, True) for n, (d, _) in BUILTIN.items()]
    for path in sorted(user_dir().glob("*.json")):
        try:
            data = json.loads(path.read_text())
            out.append((str(data.get("name", path.stem)), str(data.get("description", "User preset")), False))
        except (OSError, json.JSONDecodeError):
            continue
    return out


def _user_values(name: str) -> dict[str, object]:
    path = user_dir() / _file_name(name)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"preset '{name}' not found (presets: {', '.join(n for n, _, _ in list_presets())})") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"preset '{name}': damaged file {path} ({exc}); delete or re-save it") from exc
    values = data.get("values")
    if not isinstance(values, dict):
        raise UserError(f"preset '{name}': {path} has no 'values' table; re-save it")
    return values


def load_preset(settings, name: str) -> list[str]:
    """Apply preset ``name`` to ``settings``; return the keys it ignored (unknown or invalid)."""
    values = dict(BUILTIN[name][1]) if name in BUILTIN else _user_values(name)
    ignored: list[str] = []
    source = values.pop("source_if_empty", None)
    if source is not None and not (settings.source == "FILE" and settings.scan_loaded):
        values.setdefault("source", source)
    for key, value in values.items():
        if key not in PRESET_KEYS and key not in ("source", "grating_period_nm"):
            ignored.append(key)
            continue
        try:
            setattr(settings, key, value)
        except (TypeError, ValueError):
            ignored.append(key)
    settings.preset = name
    return ignored


def preset_values(settings) -> dict[str, object]:
    """The settings as a preset dict (:data:`PRESET_KEYS`)."""
    return {k: getattr(settings, k) for k in PRESET_KEYS}


def save_preset(settings, name: str, description: str = "", overwrite: bool = False) -> Path:
    """Save the settings as user preset ``name``; refuses to shadow a built-in or overwrite silently."""
    if name in BUILTIN:
        raise UserError(f"preset '{name}' is built in; save under another name")
    path = user_dir() / _file_name(name)
    if path.exists() and not overwrite:
        raise UserError(f"preset '{name}' exists ({path}); tick Overwrite to replace it")
    data = {"name": name, "description": description or "User preset", "values": preset_values(settings)}
    from ..precompute.atomic import atomic_write

    return atomic_write(path, json.dumps(data, indent=2))
