"""Claim files let several suite workers share one plan: a live worker's job is skipped, a dead
worker's job is taken over."""

import json
import socket
import subprocess
import sys

from stable_metarl.suite.claims import _boot_id, _start_time, claim_job, held_by_other, release_job
from stable_metarl.suite.jobs import run_suite


def write_claim(path, host, pid, **extra):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"host": host, "boot": _boot_id(), "pid": pid, "start": _start_time(pid), **extra}))


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_claim_is_exclusive_to_a_live_worker_and_taken_over_from_a_dead_one(tmp_path):
    claim = tmp_path / "toy1d" / "stable" / "seed0.claim"
    assert claim_job(claim) and claim_job(claim)  # free, then already ours
    assert not held_by_other(claim) and sorted(p.name for p in claim.parent.iterdir()) == ["seed0.claim"]
    release_job(claim)
    assert not claim.exists()

    write_claim(claim, socket.gethostname(), 1)  # pid 1 is always running
    assert held_by_other(claim) and not claim_job(claim)
    release_job(claim)  # not ours: left in place
    assert claim.exists()

    write_claim(claim, "another-host", dead_pid())  # cannot be checked from here: held
    assert not claim_job(claim)

    write_claim(claim, socket.gethostname(), 1, start="-1")  # pid 1 now, but not the process that claimed
    assert not held_by_other(claim)
    write_claim(claim, socket.gethostname(), 1, boot="an earlier boot")  # the machine restarted since
    assert not held_by_other(claim)

    write_claim(claim, socket.gethostname(), dead_pid())  # its worker died: take it over
    assert claim_job(claim)
    assert json.loads(claim.read_text())["host"] == socket.gethostname() and not held_by_other(claim)


def test_the_suite_skips_a_job_another_worker_runs(tmp_path):
    runs = tmp_path / "runs"
    write_claim(runs / "toy1d" / "stable" / "seed0.claim", socket.gethostname(), 1)
    log = []
    done = run_suite(["toy1d"], ["stable"], [0], results_dir=tmp_path / "results", runs_dir=runs, log=log.append)
    assert done == [] and log == ["skip toy1d/stable/seed0: another worker is running it"]
    assert not (tmp_path / "results" / "toy1d").exists()
