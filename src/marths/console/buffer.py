"""The live buffer: what the loop publishes for the console, shared with the console's server process.

One file mapped into memory by both processes (in ``/dev/shm`` where there is one): a header of 64-bit counters, three
text slots and a ring of ``rows`` x ``width`` float64 values. The loop is the only writer of the ring and of the
executive's slots; the server the only writer of the control slot. Nothing is locked:

* **ring**: the writer fills row ``w % rows`` and then stores ``w + 1`` in the header's row count. A reader reads the
  count, copies the rows it wants, reads the count again and keeps only the rows the writer cannot have overwritten
  meanwhile (index > count_after - rows): a consistent window, whatever the writer did during the copy;
* **text slots** (the executive's trail, the end of the run) use a sequence number: odd while the writer writes,
  incremented again when done; a reader retries while it is odd or changed during its read;
* **control**: the server writes an action and its reason, then increments the control sequence; the loop, at its
  next publish, acts on a sequence it has not seen and stores it as acknowledged.

The writer's stores are plain stores into shared memory, ordered as x86-64 orders them (stores in program order);
the reader's re-read of the counter makes a torn row impossible to keep there. A row is at most a few hundred
values, so a publish is a handful of small copies (a few microseconds, measured in ``benchmarks/bench_console.py``).
"""

from __future__ import annotations

import json
import mmap
import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["LiveBuffer", "ACTIONS", "H"]

MAGIC = 0x31736874726D  # "mrths1", little-endian
#: control actions, in the code the control slot carries
ACTIONS = ("arm", "start", "hold", "resume", "abort")


class H:
    """Slots of the header (int64)."""

    MAGIC, ROWS, SAMPLE, STATE, MISSES, TEXT_SEQ, CTL_SEQ, CTL_CODE, CTL_ACK, DONE = range(10)
    PUBLISHES, PUB_MAX_NS, PUB_TOTAL_NS, LAST_POLL_NS, DONE_SEEN, STEPS, WIDTH, NROWS, END_SEQ = range(10, 19)
    N = 32


_TEXT = 64 * 1024       # the executive's trail, tripped interlock and reason (JSON)
_CTL = 1024             # the control action's reason (UTF-8)
_END = 16 * 1024        # the end of the run: record, status, reason (JSON)


def _default_dir() -> str:
    shm = Path("/dev/shm")
    if shm.is_dir() and os.access(shm, os.W_OK):
        return str(shm)
    return tempfile.gettempdir()


class LiveBuffer:
    """The shared ring and slots (see the module docstring). ``LiveBuffer.create(width, rows)`` makes a new one
    (the writer's side, the loop's process); ``LiveBuffer.attach(path)`` maps an existing one (the server's side)."""

    def __init__(self, path: str, mm: mmap.mmap, owner: bool):
        self.path = str(path)
        self._mm = mm
        self.owner = owner
        self.hdr = np.ndarray((H.N,), np.int64, buffer=mm, offset=0)
        self.width = int(self.hdr[H.WIDTH])
        self.rows = int(self.hdr[H.NROWS])
        o = H.N * 8
        self._text = (o, _TEXT)
        o += _TEXT
        self._ctl = (o, _CTL)
        o += _CTL
        self._end = (o, _END)
        o += _END
        self.ring = np.ndarray((self.rows, self.width), np.float64, buffer=mm, offset=o)
        self._ctl_seen = int(self.hdr[H.CTL_SEQ])

    @staticmethod
    def size(width: int, rows: int) -> int:
        return H.N * 8 + _TEXT + _CTL + _END + int(width) * int(rows) * 8

    @classmethod
    def create(cls, width: int, rows: int, folder: str | None = None) -> "LiveBuffer":
        """A new buffer of ``rows`` rows of ``width`` values, in a private file (mode 0600) of ``folder``."""
        if width < 1 or rows < 2:
            raise ValueError(f"live buffer: width {width} and rows {rows} must be >= 1 and >= 2")
        fd, path = tempfile.mkstemp(prefix="marths-live-", suffix=".buf", dir=folder or _default_dir())
        try:
            n = cls.size(width, rows)
            os.ftruncate(fd, n)
            mm = mmap.mmap(fd, n)
        finally:
            os.close(fd)
        hdr = np.ndarray((H.N,), np.int64, buffer=mm, offset=0)
        hdr[:] = 0
        hdr[H.WIDTH], hdr[H.NROWS] = width, rows
        hdr[H.MAGIC] = MAGIC
        del hdr
        buf = cls(path, mm, owner=True)
        buf.ring[:] = np.nan          # every page touched now, not on the loop's first writes into it
        return buf

    @classmethod
    def attach(cls, path: str) -> "LiveBuffer":
        with open(path, "r+b") as f:
            mm = mmap.mmap(f.fileno(), 0)
        if int(np.ndarray((1,), np.int64, buffer=mm, offset=0)[0]) != MAGIC:
            raise ValueError(f"'{path}' is not a marths live buffer")
        return cls(path, mm, owner=False)

    def close(self) -> None:
        """Unmap (and remove the file, on the writer's side)."""
        self.hdr = self.ring = None
        try:
            self._mm.close()
        except (BufferError, ValueError):   # a view still alive somewhere: the mapping goes with the process
            pass
        if self.owner:
            try:
                os.unlink(self.path)
            except OSError:
                pass

    # ------------------------------------------------------------------------------------------------ writer
    def next_row(self) -> np.ndarray:
        """The ring row the next :meth:`commit` publishes (fill it, then commit)."""
        return self.ring[int(self.hdr[H.ROWS]) % self.rows]

    def commit(self) -> None:
        self.hdr[H.ROWS] += 1

    def _write_slot(self, slot, seq_index: int, data: bytes) -> None:
        off, cap = slot
        data = data[: cap - 8]
        self.hdr[seq_index] += 1                   # odd: being written
        self._mm[off:off + 8] = len(data).to_bytes(8, "little")
        self._mm[off + 8:off + 8 + len(data)] = data
        self.hdr[seq_index] += 1                   # even: done

    def write_text(self, obj) -> None:
        """The executive's slot (JSON); a trail too long for the slot keeps its last entries."""
        data = json.dumps(obj).encode()
        trail = list(obj.get("trail", [])) if isinstance(obj, dict) else []
        while len(data) > _TEXT - 8 and len(trail) > 1:
            trail = trail[len(trail) // 2:]
            data = json.dumps({**obj, "trail": trail, "trail_truncated": True}).encode()
        self._write_slot(self._text, H.TEXT_SEQ, data)

    def write_end(self, obj) -> None:
        self._write_slot(self._end, H.END_SEQ, json.dumps(obj).encode())
        self.hdr[H.DONE] = 1

    def take_control(self):
        """(action, reason) of a control request the loop has not seen yet, or None; acknowledges it."""
        seq = int(self.hdr[H.CTL_SEQ])
        if seq == self._ctl_seen:
            return None
        code = int(self.hdr[H.CTL_CODE])
        off, cap = self._ctl
        n = int.from_bytes(self._mm[off:off + 8], "little")
        reason = bytes(self._mm[off + 8:off + 8 + min(n, cap - 8)]).decode(errors="replace")
        self._ctl_seen = seq
        self.hdr[H.CTL_ACK] = seq
        return (ACTIONS[code] if 0 <= code < len(ACTIONS) else None), reason

    # ------------------------------------------------------------------------------------------------ reader
    def read_rows(self, since: int, max_rows: int) -> tuple[int, np.ndarray]:
        """(index of the first row returned, a copy of the rows written from ``since`` on, at most the last
        ``max_rows`` of them, all consistent)."""
        w1 = int(self.hdr[H.ROWS])
        lo = max(int(since), w1 - self.rows + 1, w1 - int(max_rows), 0)
        if lo >= w1:
            return w1, np.zeros((0, self.width))
        idx = np.arange(lo, w1) % self.rows
        rows = self.ring[idx]                      # fancy indexing: a copy
        w2 = int(self.hdr[H.ROWS])
        first_ok = w2 - self.rows + 1              # rows before this may have been overwritten during the copy
        if first_ok > lo:
            rows = rows[first_ok - lo:]
            lo = first_ok
        return lo, rows

    def _read_slot(self, slot, seq_index: int, tries: int = 200):
        off, cap = slot
        for _ in range(tries):
            s1 = int(self.hdr[seq_index])
            if s1 & 1:
                time.sleep(0.0005)
                continue
            n = int.from_bytes(self._mm[off:off + 8], "little")
            data = bytes(self._mm[off + 8:off + 8 + min(n, cap - 8)])
            if int(self.hdr[seq_index]) == s1:
                return json.loads(data) if data else None
        return None

    def read_text(self):
        return self._read_slot(self._text, H.TEXT_SEQ)

    def read_end(self):
        return self._read_slot(self._end, H.END_SEQ) if int(self.hdr[H.DONE]) else None

    def request(self, action: str, reason: str, timeout_s: float = 1.0) -> bool:
        """Post a control request (server side; one writer at a time: the caller holds a lock); waits up to
        ``timeout_s`` for the previous request to be taken first and for this one to be acknowledged. Returns
        whether the loop acknowledged it."""
        code = ACTIONS.index(action)
        t_end = time.monotonic() + timeout_s
        while int(self.hdr[H.CTL_ACK]) != int(self.hdr[H.CTL_SEQ]) and time.monotonic() < t_end:
            time.sleep(0.002)
        off, cap = self._ctl
        data = reason.encode()[: cap - 8]
        self._mm[off:off + 8] = len(data).to_bytes(8, "little")
        self._mm[off + 8:off + 8 + len(data)] = data
        self.hdr[H.CTL_CODE] = code
        self.hdr[H.CTL_SEQ] += 1
        seq = int(self.hdr[H.CTL_SEQ])
        while time.monotonic() < t_end + timeout_s:
            if int(self.hdr[H.CTL_ACK]) >= seq:
                return True
            time.sleep(0.002)
        return False
