"""Multi-rate numerical substructure: the model at a slower rate than the controller (thesis Sections 2.2, 2.3, 2.4.1).

The controller (compensator, setup, plant: the hybrid loop) runs at dt; the numerical substructure at the model step
Delta = ratio * dt (e.g. controller 1 kHz, model 250 Hz: ratio 4). The model's step j -> j+1 is computed while the
controller runs the ``ratio`` sub-steps of the interval, in a persistent worker (a thread: its work is BLAS matvecs
and numba kernels that release the GIL; or a forked process), so a model whose step takes longer than one controller
period still runs while the controller keeps its deadline. Between model points the controller's target comes from
the polynomial extrapolation-interpolation the thesis cites for this purpose:

* Section 2.2 (Maghareh et al. 2016b): "a multi-rate transition between numerical and experimental substructures,
  which solve the numerical model at a larger time-step; while, an adaptive polynomial interpolation-extrapolation
  scheme is used to send command displacements continuously to the experimental setup";
* Section 2.3.2 (Nakashima and Masaoka 1999, the staggered CDM) and 2.3.3 (Jung et al. 2007, Mercan and Ricles
  2009): while the next displacement is being computed the command is EXTRAPOLATED from the last computed
  displacements, and once it is available the command is INTERPOLATED towards it, for a continuous, smooth motion;
* Section 2.4.1, eq. (2.76): the extrapolation is a polynomial through equally spaced past values with Lagrange
  basis coefficients, u(t + tau Delta) = sum_i l_i(tau) u_{j-i}, l_i(tau) = prod_{m != i} (tau + m) / (m - i)
  (2.77 and 2.78 are its third and fourth order at tau = 1).

The thesis prints no equation for the multi-rate interface itself (Section 2.2 is descriptive): the scheme below is
(2.76) on the model's displacements, with the switch from extrapolation to interpolation at a FIXED sub-step, so
that the schedule -- and the response -- never depends on how fast the worker happened to be.

Schedule. Controller call n = j r + s (s = 0 .. r-1) produces the target for sample n + 1, tau = (s+1)/r model steps
after T_j = j r dt; u_j is the model's displacement at T_j in the setup's DOFs (``inner.target``); p = 1 (``"linear"``,
E(tau) = (1 + tau) u_j - tau u_j-1) or p = 2 (``"quadratic"``, E(tau) = (1+tau)(2+tau)/2 u_j - tau(2+tau) u_j-1 +
tau(1+tau)/2 u_j-2; at tau = 1: 3 u_j - 3 u_j-1 + u_j-2, the second-order member of 2.77-2.78).

* s = 0: the model step j -> j+1 is launched with the force f measured at T_j (this call's f) and the ground
  acceleration at both ends of the step, T_j (this call's ag) and T_j+1 (``ratio`` samples ahead: from the record
  given to :meth:`MultiRateSubstructure.set_ground`).
* default, ``collect = ratio`` (the model one step behind): its result is taken at the next interval's launch call
  (s = 0 of interval j+1: the worker has ``ratio`` controller periods; the controller waits there if it is not done,
  the only place it may block, counted in ``waits``). Over the interval the target is

      r(T_j + tau Delta) = E_j(tau) + (1 - tau) (c_j - u_j),       tau = 1/r, 2/r, ..., 1

  the extrapolation (2.76) through the newest model points, with c_j the command sent at T_j (the previous
  interval's prediction E_j-1(1) of u_j): the mismatch of that prediction is interpolated away over the interval,
  so the command moves continuously from where it was onto the trajectory through the new point (it reaches it at
  T_j+1, where it is the prediction E_j(1) of u_j+1). The force measured at T_j was measured at c_j, not at u_j: an
  O(Delta^(p+1)) consistency error, below the integration error of the coarser step in the tests.
* ``collect = c`` < ratio: the result is taken at sub-step c of the same interval (the worker has c periods); before
  it the target is E_j(tau), from it on it is interpolated from E_j(c/r) onto u_j+1 at tau = 1. With c = ratio - 1
  the target at T_j+1 is the model's u_j+1 itself (the force is measured at the model's displacement) but the model
  step must fit in ratio - 1 periods; c = 0 waits at the launch call (no concurrency: plain linear interpolation).

Before the first model step the history is the rest state (u_-1 = u_-2 = u_0). The inner substructure must have been
built for the model step: ``inner.dt`` (when it has one) must be ratio * dt; this block's ``dt`` is the controller's.

Workers. ``threaded=False`` computes the same schedule in the controller's own call at the launch sub-step (the
offline single-rate run of the same schedule); ``worker="thread"`` (default) a daemon thread, ``worker="process"``
a forked daemon process on its own copy of the inner block (inputs and results through shared memory). All three
give the same response, bit for bit. A thread worker shares the GIL: a host that waits for its deadline by spinning
in pure Python hands the GIL over only at the switch interval, and every release/re-acquire of the model's numpy
calls then costs the worker an interval or more (a 2 ms dense step takes 4-5 ms): the host's busy-wait should
release the GIL (``time.sleep(0)`` in the spin) or the process worker should be used.

Records at their rates: ``target`` and ``state`` (the inner's state at its last completed model step, sample and
hold) are controller-rate signals, recorded by the loop as usual; :meth:`MultiRateSubstructure.model_log` returns
the model-rate signals (model times, the model's displacements at its points, the force and ground acceleration each
model step took, the worker's compute time and the controller's wait per model step) and
:meth:`MultiRateSubstructure.model_channels` their names and units.

Host requirements (what the loop has to do): call ``set_ground(ag)`` with the loop's ground-motion matrix before the
run (without it the ground acceleration is held over the model step, ag(T_j+1) := ag(T_j): a first-order error for
the schemes that use the load at the end of the step); call ``close()`` at the end (the worker is a daemon and is
also stopped when the object is collected). While an instance is open OpenBLAS runs ``blas_threads`` threads
(process-wide, default 1: a multi-threaded matvec would take the controller's core) and, with a thread worker, the
interpreter's switch interval is ``switch_interval``; both are given back when the last instance closes.
"""

from __future__ import annotations

import math
import time
import weakref

import numpy as np

from ..blocks import Driven, Named, Signals, Stepped, Substructure
from ..errors import ConfigError
from .multirate_scheme import _ORDERS, extrapolation_coefficients, substep_weights
from .multirate_worker import (ModelStepError, _Host, _Inline, _ProcessWorker, _shutdown, _ThreadWorker,
                               set_blas_threads)

__all__ = ["MultiRateSubstructure", "ModelStepError", "extrapolation_coefficients", "substep_weights",
           "set_blas_threads"]


# ================================================================================================ the block
class MultiRateSubstructure:
    """A substructure stepped every ``ratio`` controller steps, with the targets extrapolated/interpolated between.

    ``multirate = True`` tells the loop to hand it the ground motion (``set_ground``), to let a model thread have
    the GIL while it waits for a deadline, and not to compare the inner model's step with the loop's.

    Parameters
    ----------
    inner : a :class:`marths.blocks.Substructure` built for the model step ratio * dt (e.g. a
        :class:`~marths.substructure.hybrid.NumericalSubstructure` with ``storage="dense"``)
    ratio : controller steps per model step (>= 1)
    extrapolation : ``"quadratic"`` (3 points) or ``"linear"`` (2 points), eq. (2.76)
    threaded : run the model step concurrently with the controller, in a persistent worker (False: in the
        controller's own call at the launch sub-step -- the same schedule, the same response)
    worker : ``"thread"`` (default: a daemon thread sharing the GIL, so the host's idle wait should release the GIL)
        or ``"process"`` (a forked daemon process working on its own copy of ``inner``, as it was when this block
        was built: no GIL shared; ``inner`` in this process is then not stepped -- read ``state`` and
        :meth:`model_log`)
    dt : the controller step (s); default ``inner.dt / ratio``; checked against ``inner.dt`` when both are known
    collect : the sub-step at which the model's result is taken: ``ratio`` (default) at the next interval's launch
        call, the model one step behind, the worker has ``ratio`` controller periods; 0 .. ratio - 1 within the
        interval (the worker has ``collect`` periods; ratio - 1 commands the model's point at its own time)
    ground_motion : the loop's ground-motion record (samples at dt), see :meth:`set_ground`
    switch_interval : the interpreter's switch interval (s) while a thread worker is open (None: leave it)
    blas_threads : OpenBLAS threads (process-wide, and in the worker process) while this instance is open (None: leave
        it); 1 keeps the model's BLAS off the controller's core
    wait_timeout : the longest the controller waits for one model step (s) before raising :class:`ModelStepError`
    log_state : also log the inner's full state at every model point (2 n columns)
    log_capacity : model points the log holds before it grows (default from the ground record, else 4096)
    """

    multirate = True

    def __init__(self, inner, ratio: int, *, extrapolation: str = "quadratic", threaded: bool = True,
                 worker: str = "thread", dt: float | None = None, collect: int | None = None, ground_motion=None,
                 switch_interval: float | None = 5e-5, blas_threads: int | None = 1, wait_timeout: float = 30.0,
                 log_state: bool = False, log_capacity: int | None = None):
        if isinstance(ratio, bool) or not isinstance(ratio, (int, np.integer)) or int(ratio) < 1:
            raise ConfigError(f"multirate: ratio = {ratio!r} must be an integer >= 1 (controller steps per model "
                              f"step)")
        r = int(ratio)
        key = str(extrapolation).strip().lower()
        if key not in _ORDERS:
            raise ConfigError(f"multirate: extrapolation = {extrapolation!r}: expected one of {', '.join(_ORDERS)}")
        wkind = str(worker).strip().lower()
        if wkind not in ("thread", "process"):
            raise ConfigError(f"multirate: worker = {worker!r}: expected 'thread' or 'process'")
        if not isinstance(inner, Substructure):
            have = set(dir(inner))
            for attr in ("dofs", "forces", "ground", "states", "target", "state", "reset", "step"):
                if attr not in have:
                    raise ConfigError(f"multirate: the inner substructure ({type(inner).__name__}) has no '{attr}' "
                                      f"(see marths.blocks.Substructure)")
        idt = inner.dt if isinstance(inner, Stepped) else None
        idt = float(idt) if isinstance(idt, (int, float)) and not isinstance(idt, bool) and idt > 0 else None
        if dt is not None:
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0):
                raise ConfigError(f"multirate: dt = {dt!r} s must be finite and > 0")
            if idt is not None and abs(idt - r * dt) > 1e-9 * r * dt:
                raise ConfigError(f"multirate: the inner substructure runs at dt = {idt:g} s, the model step must be "
                                  f"ratio * dt = {r} x {dt:g} = {r * dt:g} s (build it for the model step)")
        elif idt is not None:
            dt = idt / r
        self.dt = dt
        self.model_dt = None if dt is None else r * dt
        c = r if collect is None else int(collect)
        if not 0 <= c <= r:
            raise ConfigError(f"multirate: collect = {collect!r} out of range 0..{r}")
        self.inner = inner
        self.ratio = r
        self.order = _ORDERS[key]
        self.extrapolation = key
        self.collect = c
        self._late = c == r  # the result is taken at the next interval's launch call
        self.threaded = bool(threaded)
        self.worker = wkind if self.threaded else "inline"
        self.wait_timeout = float(wait_timeout)
        self.dofs, self.forces, self.ground, self.states = inner.dofs, inner.forces, inner.ground, inner.states
        if isinstance(inner, Driven):
            self.driven = inner.driven
        self.name = f"multirate({inner.name if isinstance(inner, Named) else type(inner).__name__}, 1/{r})"
        n_dof, n_g, n_f = len(self.dofs), len(self.ground), len(self.forces)
        self.target = np.zeros(n_dof)
        self.state = np.zeros(len(self.states))
        # the scheme: rows [u_j+1, u_j, u_j-1, ...] and one weight row per sub-step
        self._W = substep_weights(r, self.order, c)
        self._Wrows = [self._W[s] for s in range(r)]
        self._hist = np.zeros((self.order + 2, n_dof))
        self._hrows = [self._hist[i] for i in range(self.order + 2)]
        self._record = None
        self.log_state = bool(log_state)
        self._cap0 = log_capacity
        self._alloc_log(int(log_capacity) if log_capacity else 4096)
        self._closed = False
        self._inflight = False
        self._host = []
        _Host.acquire(switch_interval if self.worker == "thread" else None, blas_threads)
        self._host.append(True)
        try:
            if self.worker == "thread":
                self._w = _ThreadWorker(inner, n_g, n_f)
            elif self.worker == "process":
                self._w = _ProcessWorker(inner, n_g, n_f, blas_threads)
            else:
                self._w = _Inline(inner, n_g, n_f)
        except BaseException:
            self._host.clear()
            _Host.release()
            raise
        self._finalizer = weakref.finalize(self, _shutdown, self._w, self._host)
        if ground_motion is not None:
            self.set_ground(ground_motion)
        self.reset()

    # ---------------------------------------------------------------------------------------- set-up
    def set_ground(self, ground_motion) -> None:
        """The run's ground-motion record, (samples,) or (samples, components) at the controller step.

        The model step launched at controller step j r needs the ground acceleration at its end, T_j+1 = (j+1) r dt,
        ``ratio`` samples ahead of what ``step`` is given; it is read from this record (the last sample past its end).
        The record must be the one whose rows the loop passes as ``ag`` (checked at each launch).
        """
        ag = np.asarray(ground_motion, dtype=float)
        if ag.ndim == 1:
            ag = ag[:, None]
        if ag.ndim != 2 or ag.shape[1] != len(self.ground) or ag.shape[0] < 1:
            raise ConfigError(f"multirate: the ground record has shape {np.shape(ground_motion)}, expected (samples, "
                              f"{len(self.ground)})")
        self._record = np.ascontiguousarray(ag)
        need = ag.shape[0] // self.ratio + 2
        if self._cap0 is None and need > self._log_t.shape[0]:
            self._alloc_log(need)

    def _alloc_log(self, cap: int) -> None:
        n_dof, n_g, n_f = len(self.dofs), len(self.ground), len(self.forces)
        self._log_t = np.full(cap, np.nan)
        self._log_u = np.full((cap, n_dof), np.nan)
        self._log_f = np.full((cap, n_f), np.nan)
        self._log_g = np.full((cap, n_g), np.nan)
        self._log_c = np.full(cap, np.nan)
        self._log_w = np.full(cap, np.nan)
        self._log_x = np.full((cap, len(self.states)), np.nan) if self.log_state else None

    def _grow_log(self) -> None:
        old = (self._log_t, self._log_u, self._log_f, self._log_g, self._log_c, self._log_w, self._log_x)
        self._alloc_log(2 * old[0].shape[0])
        new = (self._log_t, self._log_u, self._log_f, self._log_g, self._log_c, self._log_w, self._log_x)
        for a, b in zip(old, new):
            if a is not None:
                b[: a.shape[0]] = a

    # ---------------------------------------------------------------------------------------- contract
    def reset(self) -> None:
        """Back to the start: waits for a model step in flight (its result and error are dropped), resets the inner
        block and the schedule; the worker is idle afterwards."""
        w = self._w
        if self._inflight:
            if w.alive:
                w.wait(max(self.wait_timeout, 1.0))
            self._inflight = False
        w.take_error()
        w.reset_inner()
        self._n = 0  # controller steps taken
        self._s = 0  # sub-step in the interval
        self._j = 0  # model points completed (u_j is the last)
        self._failed = None
        self.waits = 0
        self.wait_ns_total = 0
        self.wait_ns_max = 0
        for row in self._hrows:
            np.copyto(row, w.target)
        np.copyto(self.state, w.state)
        np.copyto(self.target, w.target)
        for a in (self._log_t, self._log_u, self._log_f, self._log_g, self._log_c, self._log_w, self._log_x):
            if a is not None:
                a[:] = np.nan
        self._log_t[0] = 0.0
        self._log_u[0] = w.target
        if self._log_x is not None:
            self._log_x[0] = w.state

    def step(self, ag, ag_next, f) -> None:
        """One controller step: ground accelerations at t_n and t_n+1, force f measured at t_n -> ``target`` for t_n+1.

        ``ag_next`` is not used: the model step's end is ``ratio`` samples ahead and comes from :meth:`set_ground`.
        """
        if self._failed is not None:
            raise self._failed
        s = self._s
        if s == 0:
            if self._n > 0:  # a new interval: u_j (row 0) becomes the newest point of the history
                if self._late:
                    self._collect()
                rows = self._hrows
                for i in range(len(rows) - 1, 0, -1):
                    np.copyto(rows[i], rows[i - 1])
                if self._late:  # the command sent at T_j: the previous interval's prediction of u_j
                    np.copyto(rows[0], self.target)
            self._launch(ag, f)
        if s == self.collect:
            self._collect()
        np.dot(self._Wrows[s], self._hist, out=self.target)
        self._n += 1
        s += 1
        self._s = 0 if s == self.ratio else s

    def _launch(self, ag, f) -> None:
        if self._closed:
            raise ModelStepError("multirate: the substructure is closed (close() was called)")
        w = self._w
        j, n = self._j, self._n
        np.copyto(w.ag0, ag)
        rec = self._record
        if rec is not None:
            last = rec.shape[0] - 1
            row = rec[n if n <= last else last]
            for i in range(row.shape[0]):
                if row[i] != w.ag0[i]:
                    raise ConfigError(f"multirate: the ground acceleration passed at controller step {n} is not row "
                                      f"{n} of the record given to set_ground()")
            m = n + self.ratio
            np.copyto(w.ag1, rec[m if m <= last else last])
        else:
            np.copyto(w.ag1, w.ag0)  # no record: the ground acceleration is held over the model step
        np.copyto(w.f, f)
        if j >= self._log_t.shape[0] - 1:
            self._grow_log()
        self._log_f[j] = f
        self._log_g[j] = ag
        self._inflight = True
        w.launch()

    def _collect(self) -> None:
        w = self._w
        j = self._j
        wait = 0
        if not w.ready():
            clock = time.perf_counter_ns
            t0 = clock()
            ok = w.wait(self.wait_timeout)
            wait = clock() - t0
            self.waits += 1
            self.wait_ns_total += wait
            if wait > self.wait_ns_max:
                self.wait_ns_max = wait
            if not ok:
                why = "" if w.alive or w.kind == "inline" else " (the worker is not running)"
                self._failed = ModelStepError(f"multirate: model step {j} -> {j + 1} (t = {self._model_time(j):.4f} "
                                              f"s) did not finish within {self.wait_timeout:g} s{why}")
                raise self._failed
        self._inflight = False
        self._log_c[j] = w.compute_ns / 1e3
        self._log_w[j] = wait / 1e3
        err = w.take_error()
        if err is not None:
            exc, text = err
            self._failed = ModelStepError(f"multirate: model step {j} -> {j + 1} (t = {self._model_time(j):.4f} -> "
                                          f"{self._model_time(j + 1):.4f} s) failed: {text}")
            self._failed.__cause__ = exc
            raise self._failed
        np.copyto(self._hrows[0], w.target)
        np.copyto(self.state, w.state)
        j += 1
        self._j = j
        self._log_t[j] = self._model_time(j)
        self._log_u[j] = w.target
        if self._log_x is not None:
            self._log_x[j] = w.state

    def _model_time(self, j: int) -> float:
        return j * self.model_dt if self.model_dt is not None else float(j)

    # ---------------------------------------------------------------------------------------- records
    @property
    def model_steps(self) -> int:
        """Model steps completed."""
        return self._j

    def model_channels(self) -> dict:
        """Names and units of the model-rate channels of :meth:`model_log` (time excluded)."""
        out = {
            "model_target": self.dofs,
            "model_force": self.forces,
            "model_ground_accel": self.ground,
            "model_compute": Signals(("compute",), "us"),
            "model_wait": Signals(("wait",), "us"),
        }
        if self.log_state:
            out["model_state"] = self.states
        return out

    def model_log(self) -> dict:
        """The model-rate signals, one row per model point j = 0 .. model_steps (time T_j = j ratio dt).

        ``model_target``: the model's displacement u_j at T_j (setup DOFs); ``model_force`` / ``model_ground_accel``:
        the force and the ground acceleration the step j -> j+1 took (NaN where that step was not launched);
        ``model_compute``: the worker's time for the step j -> j+1 (us); ``model_wait``: how long the controller
        waited for it (us, 0 when it was ready); ``model_state`` with ``log_state``. Copies.
        """
        m = self._j + 1
        out = {
            "time": self._log_t[:m].copy(),
            "model_target": self._log_u[:m].copy(),
            "model_force": self._log_f[:m].copy(),
            "model_ground_accel": self._log_g[:m].copy(),
            "model_compute": self._log_c[:m, None].copy(),
            "model_wait": self._log_w[:m, None].copy(),
        }
        if self._log_x is not None:
            out["model_state"] = self._log_x[:m].copy()
        return out

    def stats(self) -> dict:
        """Waits of the controller on the worker and the worker's compute time per model step."""
        c = self._log_c[: self._j]
        c = c[np.isfinite(c)]
        return {"ratio": self.ratio, "worker": self.worker, "model_steps": int(self._j),
                "controller_steps": int(self._n), "waits": int(self.waits),
                "wait_us_total": self.wait_ns_total / 1e3, "wait_us_max": self.wait_ns_max / 1e3,
                "compute_us_median": float(np.median(c)) if c.size else float("nan"),
                "compute_us_p99": float(np.percentile(c, 99)) if c.size else float("nan"),
                "compute_us_max": float(c.max()) if c.size else float("nan"),
                "budget_us": (self.collect * self.dt * 1e6) if self.dt is not None else float("nan")}

    # ---------------------------------------------------------------------------------------- life cycle
    def close(self) -> None:
        """Stop the worker (waits for a step in flight), give back the switch interval and the BLAS threads."""
        if self._closed:
            return
        self._closed = True
        self._finalizer()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def worker_alive(self) -> bool:
        return self._w.alive

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return (f"<MultiRateSubstructure ratio={self.ratio} {self.extrapolation} collect={self.collect} "
                f"worker={self.worker} inner={self.inner!r}>")
