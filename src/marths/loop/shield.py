"""Keeping the other processes off the loop's CPU while a run lasts (``loop.shield``), as ``tuna --isolate`` does on
a machine without an isolated core, and putting them back afterwards.

Part of :mod:`marths.loop.executive` (which re-exports every name): :func:`~marths.loop.executive.apply_realtime`
shields, :func:`~marths.loop.executive.restore_realtime` puts back.
"""

from __future__ import annotations

import errno
import os
import time

PROC = "/proc"


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on (sorted), empty where the OS does not say (no ``sched_getaffinity``: not
    Linux)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:
        return []


def _stat(tid: int):
    """(parent pid, start time in clock ticks since boot) of a task, from /proc/TID/stat (fields 4 and 22); a task
    id is reused only by another task, with another start time. None when it is gone."""
    try:
        with open(f"{PROC}/{tid}/stat") as fh:
            st = fh.read()
        f = st[st.rindex(")") + 2:].split()
        return int(f[1]), int(f[19])
    except (OSError, ValueError, IndexError):
        return None


def _tasks():
    """Every (process id, thread id) of the machine that can be read."""
    try:
        pids = [int(d) for d in os.listdir(PROC) if d.isdigit()]
    except OSError:
        return
    for pid in pids:
        try:
            tids = [int(t) for t in os.listdir(f"{PROC}/{pid}/task")]
        except OSError:
            continue
        for tid in tids:
            yield pid, tid


def _now_ticks() -> int:
    return int(time.clock_gettime(time.CLOCK_BOOTTIME) * os.sysconf("SC_CLK_TCK"))


def shield_cpus(cpus) -> tuple[dict, int]:
    """Move every thread of every other process off ``cpus`` (the loop's), as ``tuna --isolate`` does on a machine
    without an isolated core: what the loop's sleep leaves of its CPU then stays idle instead of running another
    program on its caches. A thread allowed on ``cpus`` only (a per-CPU kernel thread, another pinned loop) is left
    alone, and so is this process. Returns (what :func:`unshield_cpus` needs to put them back, threads not
    permitted)."""
    cpus = set(cpus)
    me = os.getpid()
    moved, refused = {}, 0
    since = _now_ticks()
    for pid, tid in _tasks():
        if pid == me:
            continue
        try:
            old = set(os.sched_getaffinity(tid))
        except OSError:
            continue
        rest = old - cpus
        if not (old & cpus) or not rest:
            continue
        st = _stat(tid)
        try:
            os.sched_setaffinity(tid, rest)
        except OSError as exc:
            refused += exc.errno == errno.EPERM     # another user's (not a thread the kernel binds: EINVAL)
            continue
        if st is not None:
            moved[tid] = (st[1], old, rest)
    return {"since": since, "moved": moved}, refused


def unshield_cpus(shield: dict) -> int:
    """Undo :func:`shield_cpus`: each moved thread that still exists (the same start time) and still has the CPUs it
    was given gets its own back (one that changed them meanwhile keeps its choice); so do the threads and children
    that moved ones started meanwhile (they inherited the CPUs they were given). Returns the threads restored."""
    moved = shield.get("moved", {})
    if not moved:
        return 0
    back = {}                                   # tid -> (CPUs given, CPUs to put back)
    n = 0
    for tid, (start, old, rest) in moved.items():
        st = _stat(tid)
        if st is None or st[1] != start:
            continue
        back[tid] = (rest, old)
        try:
            if set(os.sched_getaffinity(tid)) == rest:
                os.sched_setaffinity(tid, old)
                n += 1
        except OSError:
            continue
    since = shield.get("since", 0)
    young = []
    for pid, tid in _tasks():
        if tid in moved:
            continue
        st = _stat(tid)
        if st is not None and st[1] >= since:
            young.append((st[1], pid, tid, st[0]))
    for _, pid, tid, ppid in sorted(young):     # parents before children
        # a new thread: its process's CPUs; a new process: its parent's
        src = back.get(pid) if pid != tid else back.get(ppid)
        if src is None:
            continue
        back[tid] = src
        try:
            if set(os.sched_getaffinity(tid)) == src[0]:
                os.sched_setaffinity(tid, src[1])
                n += 1
        except OSError:
            continue
    return n

