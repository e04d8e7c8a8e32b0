"""Atomic file writes: a crash never leaves a half-written file behind."""

from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # os.open with mode 0666 gives what open() would (0666 & ~umask); mkstemp's 0600 would make
    # results unreadable to anyone else, and reading the umask means setting it process-wide
    tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def finite_or_none(obj):
    """``obj`` with every NaN or infinite float replaced by None, recursively (dicts, lists, tuples).

    Python's json writes NaN as a bare ``NaN`` token, which strict JSON readers (jq, browsers)
    reject; an undefined value (e.g. the stability of a split that was never solved) becomes null.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj


def strict_dumps(obj, **kwargs) -> str:
    """``json.dumps`` that strict parsers accept: non-finite floats become null."""
    return json.dumps(finite_or_none(obj), allow_nan=False, **kwargs)


def atomic_write_json(path: str | Path, obj, indent: int | None = 2) -> None:
    """Writes ``obj`` as strict JSON (non-finite floats as null), atomically."""
    atomic_write_text(path, strict_dumps(obj, indent=indent))


def _nan_for_null(record: dict) -> dict:
    return {k: float("nan") if v is None else v for k, v in record.items()}


def read_metrics(path: str | Path) -> list[dict]:
    """A run's metrics.jsonl, one record per epoch. Every value of a record is a number, so a null
    (a non-finite value when written) reads back as NaN. A torn last line (the writer killed
    mid-line) is dropped; any other unreadable line raises ValueError naming the file and line."""
    path = Path(path)
    lines = path.read_text().splitlines()
    records = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            records.append(_nan_for_null(json.loads(line)))
        except json.JSONDecodeError as err:
            if i == len(lines):  # only the last line can be torn by a kill
                break
            raise ValueError(f"{path}, line {i}: not a JSON record ({err.msg}); the file is corrupt") from None
    return records
