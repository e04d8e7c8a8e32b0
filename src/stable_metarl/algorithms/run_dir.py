"""Who may write a run directory, and what a directory holding a run may be used for.

A run directory belongs to one training process at a time: ``RunLock`` holds an exclusive
``flock`` on ``<run>/.lock`` (the OS releases it when the holder dies, so a kill -9 never leaves
a stale lock) and records the holder's PID for the refusal message.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path


class RunDirError(ValueError):
    """The run directory cannot be used as asked; the message says why and what to do."""


#: what ``--resume`` may change (anything else would make the continued run another experiment)
RESUMABLE_KEYS = (
    "train.epochs",
    "train.eval_interval",
    "train.checkpoint_interval",
    "train.threads",
    "train.device",  # a checkpoint loads on any device
)

#: files whose presence means the directory already holds a run
RUN_FILES = ("config.yaml", "metrics.jsonl", "checkpoints/last.pt")


class RunLock:
    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self.fd: int | None = None

    def acquire(self) -> RunLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunDirError(
                f"{self.path.parent} is being trained by another process (PID {holder}); "
                "wait for it to finish or use another --run-dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor releases the flock
            self.fd = None


def prepare_run_dir(run_dir: Path) -> None:
    """Create the directory, or refuse a path that cannot be one."""
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirError(f"--run-dir {run_dir}: is a file, not a directory")
    run_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(run_dir, os.W_OK):
        raise RunDirError(f"--run-dir {run_dir}: not writable")


def holds_a_run(run_dir: Path) -> bool:
    return any((run_dir / name).exists() for name in RUN_FILES)


def clear_run(run_dir: Path) -> None:
    """Delete a previous run's files (``--restart``), keeping the lock this process holds."""
    for child in run_dir.iterdir():
        if child.name == ".lock":
            continue
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()


def remove_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporary files of atomic writes that a kill interrupted (``.<name>.<hex>.tmp``)."""
    stale = [p for p in run_dir.rglob(".*.tmp") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale
