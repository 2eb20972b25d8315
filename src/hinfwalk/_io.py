"""Small file helpers: readable JSON, atomic writes."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def dumps(data: dict[str, Any]) -> str:
    """JSON with one top-level key per line (matrices stay on one line each)."""
    body = ",\n".join(f" {json.dumps(str(k))}: {json.dumps(v)}" for k, v in data.items())
    return "{\n" + body + "\n}\n"


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
