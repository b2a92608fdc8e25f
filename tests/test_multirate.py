"""Multi-rate substructure (issue 11, item 3; thesis Sections 2.2, 2.3.2, 2.4.1): the model at 250 Hz under a 1 kHz
controller, its step in a worker (thread or process), the targets extrapolated/interpolated between model steps.

* the scheme's weights: Lagrange extrapolation (2.76; 3 u_j - 3 u_j-1 + u_j-2 one model step ahead), polynomial
  exactness, the interpolation onto the new model point;
* (1) threaded / process and offline (``threaded=False``) runs of the same schedule are bit for bit identical, on a
  dense model with a spring specimen fed back, and inside the HybridLoop with an actuator plant;
* (2) the multi-rate response against the single-rate response of the same structure at the controller rate
  (quadratic: 0.39 % of the peak with the default schedule, 0.25 % with the model's point commanded at its time);
* (3) the controller's cost at 1 kHz with a dense model whose step takes ~2.1 ms (N = 1200), paced by
  busy-waiting: the response is always the offline one; the 20 % goal (p99.9 < 200 us) is measured by
  benchmarks/bench_multirate.py -- it depends on this shared host;
* (4) reset() mid-way; (5) close()/collection end the worker; an exception in the model step surfaces at the
  controller's next wait naming the model step.
"""

from __future__ import annotations

import gc
import os
import resource
import threading
import time

import numpy as np
import pytest

from marths.blocks import Signals
from marths.control.compensators import NoCompensation
from marths.errors import ConfigError
from marths.loop import HybridLoop
from marths.plant import LTIModel, LTIPlant, Specimen
from marths.records import load_record, prepare_record
from marths.setup.actuators import ActuatorSetup
from marths.substructure.hybrid import NumericalSubstructure
from marths.substructure.models import shear_building
from marths.substructure.multirate import (ModelStepError, MultiRateSubstructure, extrapolation_coefficients,
                                           substep_weights)

DOFS = Signals(("x",), "mm")
DT = 1e-3
R = 4


def elcentro(seconds: float, dt: float = DT) -> np.ndarray:
    return np.ascontiguousarray(prepare_record(load_record("elcentro"), dt, 1.0, duration=seconds)[:, None])


def drive(sub, ag: np.ndarray, ke: float = 0.0, steps: int | None = None):
    """Drive a substructure directly, the loop's order: force measured at the target of this sample (an ideal
    actuator on a linear spring ke), then the step. Returns the targets and states sent for samples 1..n."""
    n = len(ag) if steps is None else steps
    agn = np.vstack([ag[1:], ag[-1:]])
    f = np.zeros(len(sub.forces))
    out = np.zeros((n, len(sub.dofs)))
    st = np.zeros((n, len(sub.states)))
    for k in range(n):
        f[0] = ke * sub.target[0]
        sub.step(ag[k], agn[k], f)
        out[k] = sub.target
        st[k] = sub.state
    return out, st


def building(n, m=0.01, k=100.0):
    """Rayleigh 5 % at the first and the last mode: no mode over-damped (rk4 stays stable at 4 ms)."""
    return shear_building(n, m=m, k=k, zeta=0.05, modes=(1, n) if n > 1 else (1, 1))


def numerical(model, scheme, dt, ke=0.0):
    return NumericalSubstructure(model, scheme, dt, dofs=DOFS, storage="dense", k_exp=ke)


# ----------------------------------------------------------------------------------------------- the scheme
def test_lagrange_weights_are_eq_2_76():
    assert np.allclose(extrapolation_coefficients(1, 1.0), [2, -1])
    assert np.allclose(extrapolation_coefficients(2, 1.0), [3, -3, 1])  # the order-2 member of 2.77/2.78
    assert np.allclose(extrapolation_coefficients(3, 1.0), [4, -6, 4, -1])  # (2.77)
    assert np.allclose(extrapolation_coefficients(4, 1.0), [5, -10, 10, -5, 1])  # (2.78)
    for p in (1, 2):
        for tau in (0.0, 0.25, 0.5, 0.75, 1.0):
            c = extrapolation_coefficients(p, tau)
            nodes = -np.arange(p + 1.0)
            for q in range(p + 1):  # exact for polynomials up to degree p
                assert c @ nodes**q == pytest.approx(tau**q, abs=1e-13)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("collect", [0, 1, 2, 3, 4])
def test_substep_weights_keep_constants_and_land_on_the_new_point(order, collect):
    W = substep_weights(R, order, collect)
    assert W.shape == (R, order + 2)
    assert np.allclose(W.sum(axis=1), 1.0)
    if collect < R:
        for s in range(collect):
            assert W[s, 0] == 0.0  # the new point is not used before it is collected
        assert np.allclose(W[R - 1], np.eye(order + 2)[0])  # the target at T_j+1 is u_j+1 itself
    else:  # one step behind: the old command's mismatch fades out, the last sub-step is the prediction E_j(1)
        assert np.allclose(W[:, 0], 1.0 - np.arange(1, R + 1) / R)
        assert np.allclose(W[R - 1, 1:], extrapolation_coefficients(order, 1.0))


class Trajectory:
    """A stand-in substructure whose model displacement is a given function of its model step (no dynamics)."""

    def __init__(self, fn, dt):
        self.fn, self.dt = fn, dt
        self.dofs, self.forces, self.ground = DOFS, Signals(("f_x",), "kN"), Signals(("ag_x",), "mm/s^2")
        self.states = Signals(("u1", "v1"), ("mm", "mm/s"))
        self.target, self.state = np.zeros(1), np.zeros(2)
        self.calls = []
        self.reset()

    def reset(self):
        self.j = 0
        self.target[0] = self.fn(0.0)
        self.state[:] = (self.target[0], 0.0)

    def step(self, ag, ag_next, f):
        self.calls.append((float(ag[0]), float(ag_next[0]), float(f[0])))
        self.j += 1
        self.target[0] = self.fn(self.j * self.dt)
        self.state[0] = self.target[0]


@pytest.mark.parametrize("collect", [R, R - 1])
@pytest.mark.parametrize("extrapolation,poly", [("linear", lambda t: 3.0 + 2.0 * t),
                                                ("quadratic", lambda t: 1.0 - 4.0 * t + 30.0 * t * t)])
def test_targets_reproduce_a_polynomial_of_the_scheme_s_order(extrapolation, poly, collect):
    """The history before t = 0 is the rest state, so the check starts once the history is the polynomial's."""
    inner = Trajectory(poly, R * DT)
    sub = MultiRateSubstructure(inner, R, extrapolation=extrapolation, threaded=False, collect=collect,
                                blas_threads=None)
    n = 200
    out, _ = drive(sub, np.zeros((n, 1)))
    t = DT * np.arange(1, n + 1)
    start = (2 + 2) * R  # after ``order`` + 1 model points and one exact prediction
    assert np.allclose(out[start:, 0], poly(t[start:]), rtol=0, atol=1e-9)
    assert inner.dt == pytest.approx(R * sub.dt)


def test_schedule_force_and_ground_of_each_model_step():
    """The step launched at controller step j r takes the force measured there and ag at both ends of the step."""
    inner = Trajectory(lambda t: 0.0, R * DT)
    n = 40
    ag = np.arange(n, dtype=float)[:, None] * 10.0
    sub = MultiRateSubstructure(inner, R, threaded=False, ground_motion=ag, blas_threads=None)
    agn = np.vstack([ag[1:], ag[-1:]])
    f = np.zeros(1)
    for k in range(n):
        f[0] = 1000.0 + k  # the force measured at controller step k
        sub.step(ag[k], agn[k], f)
    assert len(inner.calls) == n // R
    for j, (a0, a1, fj) in enumerate(inner.calls):
        assert a0 == ag[j * R, 0] and fj == 1000.0 + j * R
        assert a1 == ag[min((j + 1) * R, n - 1), 0]
    log = sub.model_log()  # the last step (9 -> 10) is in flight: its result is taken at the next call
    assert sub.model_steps == n // R - 1
    assert np.allclose(log["time"], R * DT * np.arange(n // R))
    assert np.array_equal(log["model_force"][:, 0], 1000.0 + R * np.arange(n // R))
    assert np.array_equal(log["model_ground_accel"][:, 0], ag[::R, 0])
    assert set(sub.model_channels()) == set(log) - {"time"}
    with pytest.raises(ConfigError, match="not row 0 of the record"):
        sub.reset()
        sub.step(ag[3], agn[3], f)


def test_the_inner_step_must_be_the_model_step():
    model = building(3)
    with pytest.raises(ConfigError, match="ratio \\* dt"):
        MultiRateSubstructure(numerical(model, "rk4", DT), R, dt=DT, threaded=False)
    with pytest.raises(ConfigError, match="ratio"):
        MultiRateSubstructure(numerical(model, "rk4", DT), 0)
    with pytest.raises(ConfigError, match="extrapolation"):
        MultiRateSubstructure(numerical(model, "rk4", R * DT), R, extrapolation="cubic")
    sub = MultiRateSubstructure(numerical(model, "rk4", R * DT), R, threaded=False)
    assert sub.dt == pytest.approx(DT) and sub.model_dt == pytest.approx(R * DT)  # the loop checks dt against its own
    assert sub.dofs is sub.inner.dofs and sub.states is sub.inner.states and sub.driven == sub.inner.driven


def test_ratio_one_collected_at_once_is_the_inner_substructure():
    model = building(6)
    ag = elcentro(3.0)
    ref = drive(numerical(model, "kr-alpha", DT, 10.0), ag, 10.0)
    with MultiRateSubstructure(numerical(model, "kr-alpha", DT, 10.0), 1, collect=0, ground_motion=ag) as sub:
        out = drive(sub, ag, 10.0)
    assert np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1])


# --------------------------------------------------------------------------- (1) threaded == offline schedule
@pytest.mark.parametrize("worker", ["thread", "process"])
@pytest.mark.parametrize("scheme", ["kr-alpha", "rk4"])
def test_threaded_and_offline_runs_are_identical(scheme, worker):
    """The same inner block run offline, then in the worker: bit for bit. A separately built inner block differs only
    by the rounding of its matrices (products formed at construction, BLAS threads): within 1e-12 of the peak."""
    model = building(200, m=0.005, k=200.0)  # dense storage: BLAS matvecs in the worker
    ag = elcentro(4.0)
    inner = numerical(model, scheme, R * DT, 20.0)
    with MultiRateSubstructure(inner, R, threaded=False, ground_motion=ag) as off:
        a = drive(off, ag, 20.0)
        la = off.model_log()
    with MultiRateSubstructure(inner, R, worker=worker, ground_motion=ag) as thr:
        assert thr.worker_alive and thr.worker == worker
        b = drive(thr, ag, 20.0)
        lb = thr.model_log()
    assert np.abs(a[0]).max() > 0.1
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    for key in ("time", "model_target", "model_force", "model_ground_accel"):
        assert np.array_equal(la[key], lb[key], equal_nan=True), key
    assert off.waits == 0 and thr.model_steps == off.model_steps == len(ag) // R
    with MultiRateSubstructure(numerical(model, scheme, R * DT, 20.0), R, worker=worker, ground_motion=ag) as other:
        c = drive(other, ag, 20.0)
    assert np.abs(c[0] - a[0]).max() <= 1e-12 * np.abs(a[0]).max()


def test_in_the_hybrid_loop_threaded_equals_offline():
    """The HybridLoop with an actuator plant (20 Hz first order) and a spring specimen; the loop is not paced here,
    so the controller waits for the worker at nearly every model step -- the response is the same."""
    n = 3000
    ag = prepare_record(load_record("elc"), DT, 0.5, n * DT)
    model = building(40, m=0.005, k=200.0)
    results = []
    for threaded in (False, True, "process"):
        setup = ActuatorSetup(1, stroke_mm=[[-50.0, 50.0]])
        plant = LTIPlant(LTIModel.from_tf([1.0], [1 / (2 * np.pi * 20.0), 1.0]), DT, actuators=setup.actuators,
                         specimen=Specimen(stiffness=5.0))
        inner = NumericalSubstructure(model, "kr-alpha", R * DT, dofs=setup.dofs, forces=setup.forces,
                                      storage="dense", k_exp=5.0)
        sub = MultiRateSubstructure(inner, R, threaded=bool(threaded),
                                    worker="process" if threaded == "process" else "thread")
        sub.set_ground(ag)  # what the loop has to do: the ground at the end of each model step is R samples ahead
        res = HybridLoop(sub, NoCompensation(dofs=setup.dofs), setup, plant, ag, DT).run()
        assert not res.aborted, res.abort_reason
        results.append((res, sub.model_log()))
        sub.close()
    (r0, l0) = results[0]
    for r1, l1 in results[1:]:
        for name in ("target", "command", "measured", "restoring_force", "substructure_state"):
            assert np.array_equal(r0.data[name], r1.data[name]), name
        assert np.array_equal(l0["model_target"], l1["model_target"])
    assert np.abs(r0.data["target"]).max() > 0.05
    # the state recorded at the controller rate is the model's at its last completed step (sample and hold)
    x = r0.data["substructure_state"][:, 0]
    changes = np.flatnonzero(np.diff(x)) + 1  # the samples at which the recorded state changes
    assert changes.size > n // R // 2 and np.all(changes % R == 1)  # once per model step, after its collection


# --------------------------------------------------------------- (2) against the single-rate response at 1 kHz
@pytest.mark.parametrize("collect", [R, R - 1])
def test_multirate_agrees_with_the_single_rate_response_at_the_controller_rate(collect):
    """5-story building (f1 = 0.72 Hz, f5 = 4.9 Hz), spring specimen k_e = 10 % of a story fed back, El Centro 20 s,
    rk4: the model at 250 Hz against the same structure and scheme at 1 kHz, over every controller sample.
    Measured here (max error over the run, % of the peak 2.66 mm): default schedule (one step behind) quadratic
    0.39 %, linear 1.30 %; collect = ratio - 1 (the model's point commanded at its time) quadratic 0.26 %, linear
    0.91 %. The 1 % goal is the quadratic scheme's; most of what remains is rk4's own error at 4 ms instead of 1 ms."""
    model = building(5)
    ke = 10.0
    ag = elcentro(20.0)
    ref, _ = drive(numerical(model, "rk4", DT, ke), ag, ke)
    peak = np.abs(ref).max()
    errs = {}
    for ex in ("quadratic", "linear"):
        sub = MultiRateSubstructure(numerical(model, "rk4", R * DT, ke), R, extrapolation=ex, threaded=False,
                                    collect=collect, ground_motion=ag)
        out, _ = drive(sub, ag, ke)
        errs[ex] = np.abs(out - ref).max() / peak
    print(f"collect={collect}: multi-rate 250 Hz / 1 kHz against single-rate 1 kHz: quadratic "
          f"{100 * errs['quadratic']:.3f} %, linear {100 * errs['linear']:.3f} % of the peak ({peak:.3f} mm)")
    assert errs["quadratic"] < 0.01
    assert errs["linear"] < 0.02


def test_without_specimen_ground_motion_only():
    model = building(3)
    ag = elcentro(15.0)
    ref, _ = drive(numerical(model, "rk4", DT), ag)
    sub = MultiRateSubstructure(numerical(model, "rk4", R * DT), R, threaded=False, ground_motion=ag)
    out, _ = drive(sub, ag)
    assert np.abs(out - ref).max() < 0.01 * np.abs(ref).max()


# ------------------------------------------------------------------------------- (3) the controller's cost
N_DENSE = 1200  # KR-alpha, dense: one model step ~2.1 ms on this machine (2 vCPUs), see the benchmark


def _cpu_jiffies():
    with open("/proc/stat", encoding="ascii") as fh:
        vals = [int(v) for v in fh.readline().split()[1:]]
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    return sum(vals[:8]), idle


def _own_cpu_s():
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _paced(sub, ag, steps, wait="spin"):
    """The controller loop at 1 kHz: a few us of other work, the substructure's step, then the wait for the
    deadline: ``"spin"`` busy-waits on perf_counter in pure Python (as HybridLoop(pace=True)); ``"hybrid"`` sleeps
    until 200 us before the deadline and busy-waits the rest calling time.sleep(0) (which releases the GIL);
    ``None`` does not wait (the offline reference)."""
    agn = np.ascontiguousarray(np.vstack([ag[1:], ag[-1:]]))
    A = np.random.default_rng(1).normal(size=(6, 6)) * 0.1
    x, y, f = np.zeros(6), np.zeros(6), np.zeros(1)
    comp = np.zeros(steps, dtype=np.int64)
    out = np.zeros(steps)
    clock = time.perf_counter_ns
    sleep = time.sleep
    period = int(round(DT * 1e9))
    deadline = clock() + period
    for k in range(steps):
        t0 = clock()
        np.dot(A, x, out=y)
        x[0] = 0.5 * y[0] + sub.target[0]
        f[0] = 20.0 * sub.target[0]
        sub.step(ag[k], agn[k], f)
        comp[k] = clock() - t0
        out[k] = sub.target[0]
        if wait == "spin":
            while clock() < deadline:
                pass
        elif wait == "hybrid":
            rest = deadline - clock() - 200_000
            if rest > 0:
                sleep(rest / 1e9)
            while clock() < deadline:
                sleep(0)
        deadline += period
    return comp / 1e3, out


@pytest.fixture(scope="module")
def dense_case():
    """The dense model of the timing test, its ground motion, the offline response and its step time alone."""
    steps = 4000
    model = shear_building(N_DENSE, m=0.005, k=200.0, zeta=0.05)
    ag = elcentro((steps + 10) * DT)[: steps + 1]
    inner = NumericalSubstructure(model, "kr-alpha", R * DT, dofs=DOFS, storage="dense", k_exp=20.0)
    with MultiRateSubstructure(inner, R, threaded=False, ground_motion=ag) as off:  # BLAS at one thread
        f, a0 = np.zeros(1), np.array([1000.0])
        for _ in range(5):
            inner.step(a0, a0, f)
        alone = []
        for _ in range(60):
            t0 = time.perf_counter_ns()
            inner.step(a0, a0, f)
            alone.append((time.perf_counter_ns() - t0) / 1e3)
        off.reset()
        _, ref = _paced(off, ag, steps, wait=None)  # the offline run of the same schedule
    return inner, ag, ref, float(np.median(alone)), steps


@pytest.mark.parametrize("worker,wait", [("process", "spin"), ("thread", "hybrid")],
                         ids=["process-busy-wait", "thread-sleep-then-busy-wait"])
def test_controller_cost_with_a_dense_model_at_250_hz(dense_case, worker, wait, record_property):
    """The controller's compute per step (its other work and the substructure's step, not the wait for the
    deadline) with the dense model running at 250 Hz beside it: the goal is p99.9 below 20 % of the 1 ms period.

    Always asserted: the response is the offline schedule's bit for bit, every model step ran, the controller's
    median cost is a few us. The goal itself depends on the host: on this shared 2-vCPU machine a busy-waiting
    controller and the worker need both CPUs, and any other process (or a step that runs past its 4 ms budget)
    makes the controller wait. The timing goal is therefore measured by benchmarks/bench_multirate.py, not
    asserted here (the figures are printed). A thread worker shares the GIL, so it is
    paced by sleeping until 200 us before the deadline and busy-waiting with time.sleep(0); the process worker
    shares nothing and takes the pure-Python busy-wait of HybridLoop(pace=True)."""
    inner, ag, ref, model_us, steps = dense_case
    with MultiRateSubstructure(inner, R, worker=worker, ground_motion=ag) as sub:
        _paced(sub, ag, 24, wait=None)  # warm-up: the worker's first step touches its pages
        sub.reset()
        gc.collect()
        gc.freeze()  # a full collection of the test process's heap would stall the controller (not the block's)
        try:
            tot0, idle0 = _cpu_jiffies()
            own0, wall0 = _own_cpu_s(), time.perf_counter()
            us, out = _paced(sub, ag, steps, wait=wait)
            tot1, idle1 = _cpu_jiffies()
            own1, wall1 = _own_cpu_s(), time.perf_counter()
        finally:
            gc.unfreeze()
        st = sub.stats()
    hz = os.sysconf("SC_CLK_TCK")
    ncpu = os.cpu_count() or 1
    busy_cpus = ((tot1 - tot0) - (idle1 - idle0)) / hz / (wall1 - wall0)
    own_cpus = (own1 - own0) / (wall1 - wall0)
    if worker == "process":
        own_cpus += st["compute_us_median"] * st["model_steps"] / 1e6 / (wall1 - wall0)  # the child's share
    others = max(0.0, busy_cpus - own_cpus)
    p50, p99, p999, mx = np.percentile(us, [50, 99, 99.9, 100])
    report = (f"[{worker}, {wait}] N = {N_DENSE} DOF dense KR-alpha, model step alone {model_us:.0f} us (median), "
              f"at {1 / (R * DT):g} Hz under a {1 / DT:g} Hz controller: controller compute p50 {p50:.1f} us, p99 "
              f"{p99:.1f} us, p99.9 {p999:.1f} us, max {mx:.1f} us; waits on the worker {st['waits']} of "
              f"{st['model_steps']} model steps (longest {st['wait_us_max']:.0f} us), worker compute p50 "
              f"{st['compute_us_median']:.0f} us p99 {st['compute_us_p99']:.0f} us; other processes used about "
              f"{others:.2f} of {ncpu} CPUs during the run")
    print(report)
    record_property(f"multirate_timing_{worker}", report)
    assert np.array_equal(out, ref)  # whatever the timing, the response is the offline schedule's
    assert st["model_steps"] == steps // R - 1  # all ran at 250 Hz (the last is collected at the next interval)
    # the timing itself (goal: p99.9 below 20 % of the period) is measured by benchmarks/bench_multirate.py


# ------------------------------------------------------------------------------------ (4) reset, (5) life cycle
@pytest.mark.parametrize("worker", ["thread", "process"])
def test_reset_mid_way_restarts_the_schedule_and_leaves_the_worker_idle(worker):
    model = building(150, m=0.005, k=200.0)
    ag = elcentro(2.0)
    with MultiRateSubstructure(numerical(model, "kr-alpha", R * DT, 20.0), R, worker=worker, ground_motion=ag) as sub:
        ref = drive(sub, ag, 20.0)
        sub.reset()
        drive(sub, ag, 20.0, steps=4 * 37 + 2)  # stop with a model step in flight
        assert sub._inflight
        sub.reset()
        assert not sub._inflight and not sub._w.ready()  # idle: nothing in flight, nothing to collect
        if worker == "thread":
            assert sub._w.go.locked() and sub._w.done.locked()  # the worker blocks on 'go', waiting for work
        assert sub.model_steps == 0 and sub.waits == 0 and np.all(sub.target == 0.0)
        again = drive(sub, ag, 20.0)
    assert np.array_equal(ref[0], again[0]) and np.array_equal(ref[1], again[1])


def _workers():
    return [t for t in threading.enumerate() if t.name == "marths-multirate-model"]


def test_close_and_collection_end_the_worker_thread():
    before = len(_workers())
    sub = MultiRateSubstructure(numerical(building(4), "rk4", R * DT), R)
    th = sub._w.thread
    assert th.daemon and th.is_alive() and len(_workers()) == before + 1
    drive(sub, np.zeros((10, 1)))
    sub.close()
    assert not th.is_alive() and sub.closed and not sub.worker_alive
    sub.close()  # idempotent
    with pytest.raises(ModelStepError, match="closed"):
        sub.reset()
        sub.step(np.zeros(1), np.zeros(1), np.zeros(1))
    sub2 = MultiRateSubstructure(numerical(building(4), "rk4", R * DT), R)
    th2 = sub2._w.thread
    drive(sub2, np.zeros((6, 1)))  # a step in flight
    del sub2
    gc.collect()
    th2.join(timeout=5.0)
    assert not th2.is_alive()
    assert len(_workers()) == before


def test_close_and_collection_end_the_worker_process():
    sub = MultiRateSubstructure(numerical(building(4), "rk4", R * DT), R, worker="process")
    proc = sub._w.proc
    assert proc.daemon and proc.is_alive()
    drive(sub, np.zeros((6, 1)))  # a step in flight
    sub.close()
    assert not proc.is_alive() and proc.exitcode == 0 and not sub.worker_alive
    sub2 = MultiRateSubstructure(numerical(building(4), "rk4", R * DT), R, worker="process")
    proc2 = sub2._w.proc
    del sub2
    gc.collect()
    proc2.join(timeout=5.0)
    assert not proc2.is_alive()


def test_a_dead_worker_process_is_reported_at_the_wait():
    sub = MultiRateSubstructure(numerical(building(4), "rk4", R * DT), R, worker="process", wait_timeout=2.0)
    sub._w.proc.kill()
    sub._w.proc.join()
    with pytest.raises(ModelStepError, match=r"model step 0 -> 1 .* not running"):
        drive(sub, np.zeros((R + 1, 1)))
    sub.close()


def test_the_interpreter_settings_come_back_after_the_last_close():
    import sys

    gc.collect()  # instances of earlier tests that were not closed are finalized here
    sw = sys.getswitchinterval()
    a = MultiRateSubstructure(numerical(building(2), "rk4", R * DT), R, switch_interval=1e-4)
    b = MultiRateSubstructure(numerical(building(2), "rk4", R * DT), R, switch_interval=1e-4)
    assert sys.getswitchinterval() == pytest.approx(1e-4)
    a.close()
    assert sys.getswitchinterval() == pytest.approx(1e-4)  # b is still open
    b.close()
    assert sys.getswitchinterval() == pytest.approx(sw)


class Failing(Trajectory):
    def __init__(self, fail_at, dt):
        super().__init__(lambda t: t, dt)
        self.fail_at = fail_at

    def step(self, ag, ag_next, f):
        if self.j == self.fail_at:
            raise FloatingPointError("singular effective matrix")
        super().step(ag, ag_next, f)


@pytest.mark.parametrize("worker", ["inline", "thread", "process"])
def test_an_exception_in_the_model_step_surfaces_at_the_next_wait(worker):
    inner = Failing(3, R * DT)
    kw = {"threaded": False} if worker == "inline" else {"worker": worker}
    with MultiRateSubstructure(inner, R, blas_threads=None, **kw) as sub:
        ag, agn, f = np.zeros(1), np.zeros(1), np.zeros(1)
        for _ in range(4 * R):  # up to the call that waits for step 3 -> 4 (the launch of step 4)
            sub.step(ag, agn, f)
        with pytest.raises(ModelStepError, match=r"model step 3 -> 4 \(t = 0\.0120 -> 0\.0160 s\) failed: "
                                                 r"FloatingPointError: singular effective matrix") as ei:
            sub.step(ag, agn, f)
        if worker != "process":  # the process sends the text of the exception, not the object
            assert isinstance(ei.value.__cause__, FloatingPointError)
        with pytest.raises(ModelStepError, match="model step 3 -> 4"):  # the run stays failed until reset()
            sub.step(ag, agn, f)
        if worker != "inline":
            assert sub.worker_alive  # the worker survives a failed step
        sub.reset()
        for _ in range(3 * R + 1):
            sub.step(ag, agn, f)
        assert sub.model_steps == 3
