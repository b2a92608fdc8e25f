"""HTML to PDF with a headless Chromium (``marths report``): :func:`find_converter` looks for one on PATH,
:func:`html_to_pdf` prints a page to a PDF file with it.

The converter is the first of :data:`CONVERTERS` that ``shutil.which`` finds (Debian: ``apt-get install chromium``).
It runs as ``chromium --headless --print-to-pdf=OUT.pdf --no-pdf-header-footer file:///.../IN.html`` with a profile
folder of its own (a temporary one, removed afterwards, so a browser the user has open is not touched); as root it
needs ``--no-sandbox`` (the page is the report marths wrote: no script, no network resource).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import MarthsError

#: the programs looked for on PATH, in this order
CONVERTERS = ("chromium", "chromium-browser", "google-chrome")

#: longest time one conversion may take, s
TIMEOUT_S = 180.0


def find_converter() -> str | None:
    """The path of the first of :data:`CONVERTERS` on PATH, or None."""
    for name in CONVERTERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return lines[-1][:300] if lines else "no message"


def html_to_pdf(html: str | Path, pdf: str | Path, converter: str, timeout_s: float = TIMEOUT_S) -> Path:
    """Print the page ``html`` to ``pdf`` (A4, the page's own print style) with the headless browser ``converter``.

    Raises :class:`~marths.errors.MarthsError`, one line naming the file, when the browser fails, times out or
    writes no PDF.
    """
    html, pdf = Path(html).resolve(), Path(pdf)
    pdf.parent.mkdir(parents=True, exist_ok=True)
    tmp_pdf = pdf.with_name(f".{pdf.stem}.part.pdf")
    with tempfile.TemporaryDirectory(prefix="marths-pdf-") as profile:
        cmd = [converter, "--headless", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
               f"--user-data-dir={profile}", "--no-pdf-header-footer", f"--print-to-pdf={tmp_pdf.resolve()}",
               html.as_uri()]
        if hasattr(os, "geteuid") and os.geteuid() == 0:   # Chromium refuses to run as root with its sandbox
            cmd.insert(2, "--no-sandbox")
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            tmp_pdf.unlink(missing_ok=True)
            raise MarthsError(f"PDF of '{html.name}': {Path(converter).name} took more than {timeout_s:g} s") from None
        except OSError as exc:
            raise MarthsError(f"PDF of '{html.name}': {converter} cannot be run ({exc})") from None
    ok = tmp_pdf.exists() and tmp_pdf.stat().st_size > 0
    if ok:
        with open(tmp_pdf, "rb") as fh:
            ok = fh.read(5) == b"%PDF-"
    if not ok:
        tmp_pdf.unlink(missing_ok=True)
        raise MarthsError(f"PDF of '{html.name}': {Path(converter).name} wrote no PDF (exit {p.returncode}: "
                          f"{_last_line(p.stderr)})")
    os.replace(tmp_pdf, pdf)
    return pdf
