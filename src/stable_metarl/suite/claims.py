"""Claim files, so that any number of suite workers can share one plan without splitting it.

A worker that is about to run a job creates ``<run dir>.claim`` exclusively, holding its host,
boot, process id and start time, and removes it when the job's result is written. Another worker
skips a job whose claim names a live process on its own host, and takes over one whose process
has died (or whose machine has restarted since): the job then resumes from the dead worker's last
checkpoint. A claim from another host cannot be checked and counts as held (remove it by hand if
that host is gone).
"""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def _start_time(pid: int) -> str | None:
    """When the process started (clock ticks since boot; None where /proc cannot tell), so that
    a process that reused a dead worker's pid is not taken for it."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]  # field 22; the name in parentheses may hold spaces


def _holder() -> dict:
    pid = os.getpid()
    return {"host": socket.gethostname(), "boot": _boot_id(), "pid": pid, "start": _start_time(pid)}


def _alive(holder: dict) -> bool:
    if holder.get("boot") != _boot_id():
        return False  # the machine restarted since: every process of then is gone
    pid = int(holder.get("pid", -1))
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        pass
    start = _start_time(pid)
    return start is None or holder.get("start") is None or start == holder["start"]


def held_by_other(claim: Path) -> bool:
    """Whether a claim on disk names a process other than this one that may still be running."""
    try:
        holder = json.loads(claim.read_text())
    except (OSError, ValueError):
        return False  # gone (released) or unreadable
    if holder == _holder():
        return False
    return holder.get("host") != socket.gethostname() or _alive(holder)


def claim_job(claim: Path) -> bool:
    """Claim a job for this process: True if it may run the job, False if another worker holds it.

    The claim is written whole to a temporary file first and then linked into place, so that
    another worker never reads a claim that is still empty."""
    claim.parent.mkdir(parents=True, exist_ok=True)
    tmp = claim.with_name(f"{claim.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_holder()))
    try:
        os.link(tmp, claim)  # fails if the claim exists: creation and content in one step
        return True
    except FileExistsError:
        if held_by_other(claim):
            return False
        os.replace(tmp, claim)  # a dead worker's claim: take it over
        return not held_by_other(claim)  # another worker may have taken it over at the same time
    finally:
        tmp.unlink(missing_ok=True)


def release_job(claim: Path) -> None:
    if not held_by_other(claim):
        claim.unlink(missing_ok=True)
