"""The multi-rate substructure's model worker (:mod:`marths.substructure.multirate`): the host's process-wide
knobs (OpenBLAS threads, the interpreter's switch interval), and the three ways to run the model's step -- in the
controller's own call, in a persistent daemon thread (two raw locks), or in a forked daemon process (inputs and
results through one anonymous shared mapping, two semaphores).
"""

from __future__ import annotations

import ctypes
import sys
import threading
import time
from _thread import allocate_lock

import numpy as np

from ..errors import ConfigError, MarthsError


class ModelStepError(MarthsError, RuntimeError):
    """The model's step failed (or did not finish in time) in the worker; raised at the controller's next wait."""


# ================================================================================================= host knobs
def _openblas_libs():
    """ctypes handles of the OpenBLAS libraries loaded in this process (Linux: /proc/self/maps)."""
    seen, out = set(), []
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                parts = line.split()
                path = parts[-1] if len(parts) >= 6 else ""
                base = path.rsplit("/", 1)[-1].lower()
                if "openblas" in base and ".so" in base and path not in seen:
                    seen.add(path)
                    try:
                        out.append(ctypes.CDLL(path))
                    except OSError:
                        pass
    except OSError:
        pass
    return out


_SET = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads64_",
        "openblas_set_num_threads")
_GET = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads64_",
        "openblas_get_num_threads")


def set_blas_threads(n: int) -> list:
    """Set every loaded OpenBLAS to ``n`` threads (process-wide); returns [(setter, previous)] to restore."""
    done = []
    for lib in _openblas_libs():
        setter = getter = None
        for name in _SET:
            setter = getattr(lib, name, None)
            if setter is not None:
                break
        for name in _GET:
            getter = getattr(lib, name, None)
            if getter is not None:
                break
        if setter is None:
            continue
        prev = int(getter()) if getter is not None else None
        setter(int(n))
        done.append((setter, prev))
    return done


def _restore_blas(saved) -> None:
    for setter, prev in saved:
        if prev is not None:
            setter(int(prev))


class _Host:
    """The process-wide settings open instances change, restored when the last of them closes."""

    lock = threading.Lock()
    users = 0
    switch = None  # the interpreter's switch interval before the first instance
    blas: list = []  # [(setter, previous threads)] before the first instance

    @classmethod
    def acquire(cls, switch_interval, blas_threads) -> None:
        with cls.lock:
            if cls.users == 0:
                cls.switch = sys.getswitchinterval()
                cls.blas = []
            cls.users += 1
            if switch_interval is not None:
                sys.setswitchinterval(float(switch_interval))
            if blas_threads is not None:
                saved = set_blas_threads(int(blas_threads))
                if not cls.blas:
                    cls.blas = saved

    @classmethod
    def release(cls) -> None:
        with cls.lock:
            if cls.users == 0:
                return
            cls.users -= 1
            if cls.users == 0:
                if cls.switch is not None:
                    sys.setswitchinterval(cls.switch)
                _restore_blas(cls.blas)
                cls.switch, cls.blas = None, []


# ============================================================================================== the workers
class _Inline:
    """The model step in the controller's own call (``threaded=False``): the offline run of the same schedule."""

    kind = "inline"

    def __init__(self, inner, n_ground, n_forces):
        self.inner = inner
        self.ag0, self.ag1, self.f = np.zeros(n_ground), np.zeros(n_ground), np.zeros(n_forces)
        self.target, self.state = inner.target, inner.state
        self.error = None  # (exception or None, "Type: message")
        self.compute_ns = 0

    def _run(self) -> None:
        clock = time.perf_counter_ns
        t0 = clock()
        try:
            self.inner.step(self.ag0, self.ag1, self.f)
        except BaseException as exc:  # noqa: BLE001 -- surfaced at the controller's wait
            self.error = (exc, f"{type(exc).__name__}: {exc}")
        self.compute_ns = clock() - t0

    def launch(self) -> None:
        self._run()

    def ready(self) -> bool:
        return True

    def wait(self, timeout: float) -> bool:
        return True

    def take_error(self):
        err, self.error = self.error, None
        return err

    def reset_inner(self) -> None:
        self.error = None
        self.inner.reset()

    @property
    def alive(self) -> bool:
        return False

    def close(self) -> None:
        pass


class _ThreadWorker(_Inline):
    """One persistent daemon thread; two raw locks hand the work over without allocating.

    ``go`` is held while the worker is idle (the controller releases it to launch a step); ``done`` is held while a
    step is in flight (the worker releases it when the step is over; the controller's acquire consumes it).
    """

    kind = "thread"

    def __init__(self, inner, n_ground, n_forces):
        super().__init__(inner, n_ground, n_forces)
        self.go = allocate_lock()
        self.go.acquire()
        self.done = allocate_lock()
        self.done.acquire()
        self.stop = False
        self.thread = threading.Thread(target=_thread_main, args=(self,), name="marths-multirate-model",
                                       daemon=True)
        self.thread.start()

    def launch(self) -> None:
        self.go.release()

    def ready(self) -> bool:
        return self.done.acquire(False)

    def wait(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if self.done.acquire(True, max(0.0, min(left, 0.2))):
                return True
            if left <= 0 or not self.alive:
                return False

    @property
    def alive(self) -> bool:
        th = self.thread
        return th is not None and th.is_alive()

    def close(self) -> None:
        th = self.thread
        if th is None:
            return
        self.stop = True
        if self.go.locked():
            try:
                self.go.release()
            except RuntimeError:
                pass
        if th is not threading.current_thread():
            th.join(timeout=10.0)
        self.thread = None


def _thread_main(w: _ThreadWorker) -> None:
    go, done = w.go, w.done
    while True:
        go.acquire()
        if w.stop:
            break
        w._run()
        done.release()


_STEP, _RESET, _STOP = 0.0, 1.0, 2.0
_ERR_BYTES = 4096


class _ProcessWorker:
    """One persistent daemon process (fork: it works on its own copy of the inner block, as it was at the fork).

    Inputs and results go through one anonymous shared mapping (header, ag0, ag1, f, target, state, error text);
    two semaphores hand the work over. No GIL is shared with the controller.
    """

    kind = "process"

    def __init__(self, inner, n_ground, n_forces, blas_threads):
        import mmap
        import multiprocessing as mp

        if "fork" not in mp.get_all_start_methods():
            raise ConfigError("multirate: worker='process' needs the 'fork' start method (Linux); use 'thread'")
        ctx = mp.get_context("fork")
        n_dof, n_state = len(inner.target), len(inner.state)
        sizes = (4, n_ground, n_ground, n_forces, n_dof, n_state)
        nflt = sum(sizes)
        self._buf = mmap.mmap(-1, 8 * nflt + _ERR_BYTES)
        views, off = [], 0
        for sz in sizes:
            views.append(np.frombuffer(self._buf, dtype=np.float64, count=sz, offset=8 * off))
            off += sz
        self._hdr, self.ag0, self.ag1, self.f, self.target, self.state = views
        self._text = np.frombuffer(self._buf, dtype=np.uint8, count=_ERR_BYTES, offset=8 * nflt)
        self.go, self.done = ctx.Semaphore(0), ctx.Semaphore(0)
        self.compute_ns = 0
        self.inner = inner
        self.proc = ctx.Process(target=_process_main, name="marths-multirate-model", daemon=True,
                                args=(inner, self._hdr, self.ag0, self.ag1, self.f, self.target, self.state,
                                      self._text, self.go, self.done, blas_threads))
        self.proc.start()

    def launch(self) -> None:
        self._hdr[0] = _STEP
        self.go.release()

    def _took(self, ok: bool) -> bool:
        if ok:
            self.compute_ns = int(self._hdr[2])
        return ok

    def ready(self) -> bool:
        return self._took(self.done.acquire(False))

    def wait(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if self.done.acquire(True, max(0.0, min(left, 0.2))):
                return self._took(True)
            if left <= 0 or not self.alive:
                return False

    def take_error(self):
        if self._hdr[1] == 0.0:
            return None
        n = int(self._hdr[3])
        self._hdr[1] = 0.0
        return None, bytes(self._text[:n]).decode("utf-8", "replace")

    def reset_inner(self) -> None:
        self.inner.reset()  # the parent's copy, for anyone who reads it
        if not self.alive:  # closed: nothing to reset but the parent's copy
            np.copyto(self.target, self.inner.target)
            np.copyto(self.state, self.inner.state)
            return
        self._hdr[0] = _RESET
        self.go.release()
        if not self.wait(30.0):
            raise ModelStepError(f"multirate: the model process did not reset ({self._why()})")
        err = self.take_error()
        if err is not None:
            raise ModelStepError(f"multirate: the model's reset() failed: {err[1]}")

    def _why(self) -> str:
        code = self.proc.exitcode
        return "it is still running" if code is None else f"it exited with code {code}"

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.is_alive()

    def close(self) -> None:
        p = self.proc
        if p is None:
            return
        if p.is_alive():
            self._hdr[0] = _STOP
            self.go.release()
            p.join(timeout=10.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5.0)
        self.proc = None


def _process_main(inner, hdr, ag0, ag1, f, target, state, text, go, done, blas_threads):  # pragma: no cover (child)
    import gc
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the controller's to handle
    # the heap inherited from the parent is never garbage here: keep the collector off it (a full collection would
    # walk every object of the parent, ~0.1 s, and copy the pages it touches)
    gc.freeze()
    if blas_threads is not None:
        set_blas_threads(int(blas_threads))
    clock = time.perf_counter_ns
    while True:
        go.acquire()
        cmd = hdr[0]
        if cmd == _STOP:
            break
        t0 = clock()
        try:
            if cmd == _RESET:
                inner.reset()
            else:
                inner.step(ag0, ag1, f)
            np.copyto(target, inner.target)
            np.copyto(state, inner.state)
        except BaseException as exc:  # noqa: BLE001 -- surfaced at the controller's wait
            msg = f"{type(exc).__name__}: {exc}".encode("utf-8", "replace")[:_ERR_BYTES]
            text[: len(msg)] = np.frombuffer(msg, dtype=np.uint8)
            hdr[3] = len(msg)
            hdr[1] = 1.0
        hdr[2] = clock() - t0
        done.release()


def _shutdown(worker, host: list) -> None:
    """Stop the worker (idempotent) and give the process-wide settings back."""
    worker.close()
    if host:
        host.clear()
        _Host.release()
