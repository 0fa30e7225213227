"""The project's one atomic writer, and strict JSON written through it.

A reader of a file written by :func:`write_atomic` sees the old file or the new one, never a part;
:func:`write_json` writes valid JSON (no NaN or Infinity: :func:`json_safe` makes them null).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


__all__ = ["write_atomic", "json_safe", "write_json"]


def write_atomic(path: str | Path, data: str | bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` through a temporary file beside it and a rename.

    The project's one atomic writer (the analytic side's CSV writer is its own: ``analytic``
    imports nothing of ``diffbot_mj``). A reader sees the old file or the new one, never a part.

    Args:
        path: the file to write.
        data: its content; text is encoded as UTF-8.
        mode: the file's permission bits; ``None`` is 0666 less the umask (0644 usually; mkstemp would leave
            0600).

    Returns:
        ``path`` as a path.
    """
    if mode is None:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    b = data.encode() if isinstance(data, str) else data
    try:
        with open(tmp, "wb") as fh:
            fh.write(b)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def json_safe(obj: Any, errors: dict[str, str] | None = None, _path: str = "") -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (valid JSON), recording where in ``errors``.

    Dicts, lists and tuples are walked; numpy scalars and arrays become lists; any other object that is not a
    JSON scalar becomes its ``str``.

    Args:
        obj: the value to clean.
        errors: if given, filled with ``{where: "not finite (value)"}`` for each replaced value, ``where`` a path
            like ``"a.b[2]"``.
        _path: where ``obj`` is inside the outermost value (the recursion's own; callers leave it empty).

    Returns:
        The cleaned copy.
    """
    import math

    if isinstance(obj, dict):
        return {k: json_safe(v, errors, f"{_path}.{k}" if _path else str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, errors, f"{_path}[{i}]") for i, v in enumerate(obj)]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):           # numpy scalars and arrays
        return json_safe(obj.tolist(), errors, _path)
    if isinstance(obj, float) and not math.isfinite(obj):
        if errors is not None:
            errors[_path or "value"] = f"not finite ({obj!r})"
        return None
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)


def write_json(path: str | Path, obj: Any) -> Path:
    """Strict JSON (no NaN/Infinity) written atomically; non-finite values become null.

    Args:
        path: the file to write.
        obj: what to write, passed through :func:`json_safe` (indented by 2, a newline at the end).

    Returns:
        ``path`` as a path.
    """
    return write_atomic(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")
