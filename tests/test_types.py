"""The contracts type-checked (issue 22 item 3): mypy over blocks.py, the assembly layer, the loop and the procedures
(the files and settings of ``[tool.mypy]`` in pyproject.toml) finds no error."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_finds_no_error_in_the_contracts_the_assembly_the_loop_and_the_procedures():
    exe = shutil.which("mypy")
    cmd = [exe] if exe else [sys.executable, "-m", "mypy"]
    proc = subprocess.run([*cmd, "--no-incremental"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert proc.stdout.strip().startswith("Success: no issues found"), proc.stdout
