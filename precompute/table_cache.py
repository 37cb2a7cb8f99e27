"""The table cache: one content key per table set and one folder name per key (CLI and add-on alike)."""

from __future__ import annotations

import json
from pathlib import Path

from .params import BuildParams
from .table_layout import TABLES_FORMAT

__all__ = ["cache_key", "cache_folder", "CACHE_FOLDER_KEY_CHARS"]

#: Hex digits of the cache key that name a cache folder (64 bits: no collision in any
#: cache; the same ``<key16>`` the portable .blend folders use, addon/portable.py).
CACHE_FOLDER_KEY_CHARS = 16


def cache_key(scan_hash: str, params: BuildParams) -> str:
    """Content hash of everything that determines a table folder."""
    import hashlib

    blob = json.dumps({"scan": scan_hash, "params": params.to_json(), "format": TABLES_FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def cache_folder(root: str | Path, key: str) -> Path:
    """The folder under a cache ``root`` that holds the tables of cache key ``key``."""
    return Path(root) / key[:CACHE_FOLDER_KEY_CHARS]
