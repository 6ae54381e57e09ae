"""A model zip's ``data`` record (SB3's JSON of the model's settings), read without loading the model or torch."""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path
from typing import Any


def saved_model_data(model_path: str | Path) -> dict[str, Any] | None:
    """The ``data`` record of a model zip; None if there is no readable one."""
    try:
        with zipfile.ZipFile(model_path) as archive:
            data = json.loads(archive.read("data"))
    # A damaged member fails its CRC (BadZipFile), its decompression (zlib.error, EOFError) or names a compression
    # method that does not exist (NotImplementedError).
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, zlib.error, EOFError, NotImplementedError):
        return None
    return data if isinstance(data, dict) else None
