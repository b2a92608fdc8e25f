"""The suite runs on pytest-xdist (``-n auto --dist loadfile`` in pyproject.toml): one worker per CPU this process
may use (a container's CPU set, not the host's count), each test file on one worker (its module fixtures built once)."""

import os


def pytest_xdist_auto_num_workers(config):
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, n)
