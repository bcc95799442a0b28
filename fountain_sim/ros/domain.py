"""A ROS_DOMAIN_ID of one's own, for test sessions and benchmarks that start ROS graphs.

The first id in a range whose lock file can be locked exclusively is taken; the lock is held as long
as the returned handle lives, so two suites or benchmarks on one machine never share a domain, and
the id is free again when the holder exits (the kernel drops the lock with the process).
"""
from __future__ import annotations

import fcntl
import tempfile
from pathlib import Path
from typing import IO

LOCK_DIR = Path(tempfile.gettempdir()) / "fountain_sim_domains"


def take_domain_id(ids: range = range(1, 101)) -> tuple[int, IO]:
    """(domain id, lock handle): keep the handle referenced for as long as the id is in use."""
    LOCK_DIR.mkdir(exist_ok=True)
    for domain in ids:
        handle = open(LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {ids.start}..{ids.stop - 1}")
