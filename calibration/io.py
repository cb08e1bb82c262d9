"""Reading the calibration JSON files (writing goes through `tactile.files.write_json_atomic`)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def read_json(path: str | os.PathLike, what: str) -> dict:
    """Parse a JSON object; raises ValueError naming the file and ``what`` it should be."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as error:
        raise ValueError(f"{path}: cannot read the {what} ({error.strerror})") from error
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not a text (JSON) file for a {what} ({error.reason})") from error
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not valid JSON for a {what} ({error})") from error
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object for a {what}")
    return data
