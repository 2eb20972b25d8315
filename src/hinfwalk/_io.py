"""Small file helpers: readable JSON, reading JSON with clear errors, atomic writes."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import uuid
from pathlib import Path
from typing import Any


def read_json(path: Path, what: str, error: type[Exception]) -> Any:
    """The JSON document in ``path``, or ``error`` with a message naming the file.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        What the file is, for the message (``"controller file"``: "cannot read
        controller file PATH: ...").
    error : type
        The exception raised when the file cannot be read or is not JSON.
    """
    try:
        return json.loads(Path(path).read_text())
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{path} is not valid JSON: {exc.msg} (line {exc.lineno})") from None


def dumps(data: dict[str, Any]) -> str:
    """JSON with one top-level key per line (matrices stay on one line each)."""
    body = ",\n".join(f" {json.dumps(str(k))}: {json.dumps(v)}" for k, v in data.items())
    return "{\n" + body + "\n}\n"


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file beside it and one rename.

    The text goes to a uniquely named temporary file in the same folder, is flushed
    to disk (``fsync``), and replaces ``path`` with :func:`os.replace`, which is
    atomic on POSIX and Windows: a reader sees the old file or the new one, never a
    part. On any failure (also ``KeyboardInterrupt``) the temporary file is removed
    and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    # O_EXCL: a fresh file of our own; mode 0o666 less the umask, as open() would give
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def check_out_dir(path: str | Path, option: str = "--out") -> Path:
    """Check, before any work, that ``path`` can be the output folder; create nothing.

    The folder may exist (its files are replaced) or not (it is created with its
    parents when the results are written). Raises :class:`~hinfwalk.errors.InputError`
    with a one-line message if ``path`` is an existing file, lies below a file, or its
    nearest existing parent cannot be written (probed with a temporary file, which is
    removed: permission bits say nothing for root).
    """
    from hinfwalk.errors import InputError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(
            f"{option} {path} is an existing file, not a folder: give a folder to write into "
            "(it is created if needed)"
        )
    base = path
    while not base.exists():
        if base.parent == base:
            break
        base = base.parent
    if base.exists() and not base.is_dir():
        raise InputError(f"{option} {path}: {base} is a file, so no folder can be made below it")
    try:
        fd, probe = tempfile.mkstemp(prefix=".hinfwalk-probe-", dir=base)
    except OSError as exc:
        raise InputError(
            f"{option} {path}: cannot write in {base} ({exc.strerror or exc}); "
            "choose a folder you can write to"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return path
