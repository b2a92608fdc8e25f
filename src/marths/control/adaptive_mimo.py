"""Adaptive MIMO feedforward: the polynomial-matrix inverse (6.7)-(6.8) learned during the test (thesis 8.2.3).

The feedforward is the one of Chapter 6, u_k = sum_p C_p D_p r_k, with C_p the n x n coefficient matrices of
k_ij(s) = a + b s + c s^2 + d s^3 and D_p the backward differences (6.14)-(6.16). It starts from a design of the bare
rig (the plant model without the specimen, or any coefficients given) and its coefficients are updated online by
recursive least squares, so the specimen's interaction with the rig is learned while the test runs instead of from a
random test that may damage the specimen.

The regression (an inverse model identified from the loop's own signals). The command sent at step k-1 and the
measurement it produced at step k obey, for the rig's inverse written in the same polynomial form,

    u_{k-1} = sum_p Theta_p D_p y_k,

with one sample between them (the plant applies u_{k-1} over [t_{k-1}, t_k]). Both signals pass through the same
low-pass filter first (a Butterworth of ``filter_order`` at ``filter_hz``: linear filters commute, so the relation
holds for the filtered signals and the third differences of the measurement are not drowned in sensor noise). The
regressor is the 4 n backward differences of the filtered measurement, scaled by (2 pi ``scale_hz``)^-p so that
the least-squares problem is well conditioned; one covariance P (4n x 4n) serves every output row. The feedforward
that makes y_k = r_k must also undo that sample: C(s) = Theta(s) e^{s dt}, the advance taken as its cubic Taylor
polynomial, (C_0, C_1, C_2, C_3) = (T_0, T_1 + dt T_0, T_2 + dt T_1 + dt^2/2 T_0, T_3 + dt T_2 + dt^2/2 T_1 +
dt^3/6 T_0); the initial Theta is the inverse transformation of the initial design (exact up to the dropped
fourth-order terms).

Guards (each counted in ``stats``): no update while the test is quiet (the regressor's energy below ``excitation``
times its own mean over the forgetting's memory: poor excitation makes the covariance blow up in the unexcited
directions); no update on an
a-priori error beyond ``outlier`` running standard deviations (a sensor spike, a stall); the covariance trace kept
below ``p_max`` (forgetting without excitation would wind it up); every coefficient kept inside a box about the
initial design, |C_ijp - C0_ijp| <= ``bound`` * max_ij |C0_ijp| (an update that would leave it is clipped back), so a
learned inverse can never drift into a command the rig cannot follow; and a watchdog on the result. The feedforward
acts on the target only (a finite polynomial in its differences), so no update can make the rig's own loop unstable;
an update destabilizes a hybrid test through the tracking it gives: a lag is negative damping of the substructure
(thesis 2.4). So every ``window_s`` the tracking error of the learned DOFs relative to their target is measured, and a
window ``diverge`` times worse than the best one, twice in a row (one spike is not a divergence), restores the
coefficients that ran the best window and freezes the adaptation for the rest of the test (``stats``: rollbacks; windows with little motion are not judged). Adaptation
starts after ``start_s`` seconds.

Beside it (:mod:`marths.control.robust`): a robust MIMO design from the same identification data, H-infinity mixed
sensitivity (SLICOT SB10AD through python-control), compared with LQG/LTR on nominal and perturbed plants.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..keys import Key, check_options
from ..errors import ConfigError
from .compensators import _compensator_dofs, push_derivatives


@njit(cache=True)
def _biquad_chain(sos, zi, x, out):
    """Second-order sections (rows b0 b1 b2 a0 a1 a2, a0 = 1) applied per channel; zi (sections, 2, channels)."""
    for j in range(x.shape[0]):
        v = x[j]
        for s in range(sos.shape[0]):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            w = b0 * v + zi[s, 0, j]
            zi[s, 0, j] = b1 * v - a1 * w + zi[s, 1, j]
            zi[s, 1, j] = b2 * v - a2 * w
            v = w
        out[j] = v


@njit(cache=True)
def _advance(theta, scale, dt, coef):
    """coef (n, n, 4) = Theta (n, n, 4) times the cubic Taylor polynomial of e^{s dt}; Theta = theta * scale (the
    scaled regression coefficients brought back to units)."""
    h1, h2, h3 = dt, dt * dt / 2.0, dt * dt * dt / 6.0
    for i in range(theta.shape[0]):
        for j in range(theta.shape[1]):
            t0, t1 = theta[i, j, 0] * scale[0], theta[i, j, 1] * scale[1]
            t2, t3 = theta[i, j, 2] * scale[2], theta[i, j, 3] * scale[3]
            coef[i, j, 0] = t0
            coef[i, j, 1] = t1 + h1 * t0
            coef[i, j, 2] = t2 + h1 * t1 + h2 * t0
            coef[i, j, 3] = t3 + h1 * t2 + h2 * t1 + h3 * t0


def retard(coef: np.ndarray, dt: float) -> np.ndarray:
    """The inverse of :func:`_advance` (exact triangular solve): Theta with advance(Theta) = coef."""
    c = np.asarray(coef, float)
    h1, h2, h3 = dt, dt * dt / 2.0, dt * dt * dt / 6.0
    t = np.empty_like(c)
    t[..., 0] = c[..., 0]
    t[..., 1] = c[..., 1] - h1 * t[..., 0]
    t[..., 2] = c[..., 2] - h1 * t[..., 1] - h2 * t[..., 0]
    t[..., 3] = c[..., 3] - h1 * t[..., 2] - h2 * t[..., 1] - h3 * t[..., 0]
    return t


@njit(cache=True)
def _watch_tracking(r, y, act, win):
    """0. The tracking of the learned DOFs over the watchdog's window: win += (sum e^2, sum r^2)."""
    for a in range(act.shape[0]):
        e = y[act[a]] - r[act[a]]
        win[0] += e * e
        win[1] += r[act[a]] * r[act[a]]


@njit(cache=True)
def _regressor(y, u_prev, sos, zi_y, zi_u, yf, uf, hist_y, d_y, phi, scale, dt, act, nd, dist, dist0, dist_f, zi_d,
               dscale, stats):
    """1. Filter the measurement and the command it answers (the previous one), and write the regressor phi: the
    scaled backward differences of the filtered measurement of the learned DOFs, then the filtered measured
    disturbances. Returns the energy of the differences' part."""
    na = act.shape[0]
    _biquad_chain(sos, zi_y, y, yf)
    _biquad_chain(sos, zi_u, u_prev, uf)
    push_derivatives(hist_y, yf, dt, d_y)
    for q in range(nd):   # measured disturbances: deviations from their first reading
        if stats[4] == 0.0:
            dist0[q] = dist[q]
        dist_f[q] = dist[q] - dist0[q]
    if nd > 0:
        _biquad_chain(sos, zi_d, dist_f, dist_f)
    energy = 0.0
    for p in range(4):
        for a in range(na):
            v = d_y[p, act[a]] * scale[p]
            phi[p * na + a] = v
            energy += v * v
    for q in range(nd):
        phi[4 * na + q] = dist_f[q] * dscale[q]
    return energy


@njit(cache=True)
def _a_priori_errors(uf, theta, phi, scale, d_y, act, known, gamma, nd, err):
    """The a-priori errors err of every output row (the columns not adapted keep the initial design's part);
    returns their squared norm."""
    n = theta.shape[0]
    na = act.shape[0]
    e_norm = 0.0
    for i in range(n):
        acc = 0.0
        for p in range(4):
            for a in range(na):
                acc += theta[i, act[a], p] * phi[p * na + a]
            for j in range(n):
                if not known[j]:
                    continue
                acc += theta[i, j, p] * scale[p] * d_y[p, j]
        for q in range(nd):
            acc += gamma[i, q] * phi[4 * na + q]
        e = uf[i] - acc
        err[i] = e
        e_norm += e * e
    return e_norm


@njit(cache=True)
def _rls_update(theta, gamma, P, Pphi, phi, err, act, nd, lam, p_max, stats):
    """One recursive-least-squares step with forgetting lam, one covariance P for every output row; the trace of
    P kept below p_max."""
    n = theta.shape[0]
    na = act.shape[0]
    m = 4 * na + nd
    denom = lam
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += P[a, b] * phi[b]
        Pphi[a] = acc
        denom += phi[a] * acc
    for i in range(n):
        e = err[i]
        for p in range(4):
            for a in range(na):
                theta[i, act[a], p] += Pphi[p * na + a] / denom * e
        for q in range(nd):
            gamma[i, q] += Pphi[4 * na + q] / denom * e
    tr = 0.0
    for a in range(m):
        for b in range(m):
            P[a, b] = (P[a, b] - Pphi[a] * Pphi[b] / denom) / lam
        tr += P[a, a]
    if tr > p_max:
        f = p_max / tr
        for a in range(m):
            for b in range(m):
                P[a, b] *= f
        stats[3] += 1.0


@njit(cache=True)
def _clip_to_box(coef, coef0, box, stats):
    """Every coefficient kept inside the box |C_ijp - C0_ijp| <= box_p about the initial design."""
    n = coef.shape[0]
    for i in range(n):
        for j in range(n):
            for p in range(4):
                lo = coef0[i, j, p] - box[p]
                hi = coef0[i, j, p] + box[p]
                if coef[i, j, p] < lo:
                    coef[i, j, p] = lo
                    stats[5] += 1.0
                elif coef[i, j, p] > hi:
                    coef[i, j, p] = hi
                    stats[5] += 1.0


@njit(cache=True)
def _learn(energy, uf, coef, theta, coef0, box, d_y, phi, P, Pphi, scale, dt, lam, excitation, outlier, p_max,
           stats, run, act, known, err, nd, gamma):
    """The guarded update of one sample: none while the test is quiet or on an outlier, else the RLS step, the
    advance to the feedforward's coefficients and the box."""
    run[0] = lam * run[0] + (1.0 - lam) * energy     # the regressor's mean energy over the memory
    if energy <= excitation * run[0] or energy == 0.0:
        stats[1] += 1.0
        return
    e_norm = _a_priori_errors(uf, theta, phi, scale, d_y, act, known, gamma, nd, err)
    if run[2] > 10.0 and e_norm > outlier * outlier * run[1]:
        stats[2] += 1.0
        return
    run[1] = 0.999 * run[1] + 0.001 * e_norm if run[2] > 0 else e_norm
    run[2] += 1.0
    _rls_update(theta, gamma, P, Pphi, phi, err, act, nd, lam, p_max, stats)
    stats[0] += 1.0
    _advance(theta, scale, dt, coef)
    _clip_to_box(coef, coef0, box, stats)


@njit(cache=True)
def _feedforward(r, u, hist_r, d_r, coef, gamma, dscale, dist, dist0, u_prev, dt):
    """2. The feedforward with the current coefficients, u = sum_p C_p D_p r (+ the disturbances' part)."""
    n = r.shape[0]
    nd = dist.shape[0]
    push_derivatives(hist_r, r, dt, d_r)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            for p in range(4):
                acc += coef[i, j, p] * d_r[p, j]
        for q in range(nd):
            acc += gamma[i, q] * dscale[q] * (dist[q] - dist0[q])
        u[i] = acc
        u_prev[i] = acc


@njit(cache=True)
def _adapt_step(r, y, u, hist_r, d_r, coef, theta, coef0, box, sos, zi_y, zi_u, yf, uf, hist_y, d_y, phi, P, Pphi,
                u_prev, scale, dt, lam, excitation, outlier, p_max, adapt, stats, run, act, known, err, dist, dist0,
                dist_f, zi_d, gamma, dscale, win):
    """One sample of the adaptive feedforward: the watchdog's sums, the regressor, the guarded update, the command."""
    na = act.shape[0]
    nd = dist.shape[0]
    _watch_tracking(r, y, act, win)
    energy = _regressor(y, u_prev, sos, zi_y, zi_u, yf, uf, hist_y, d_y, phi, scale, dt, act, nd, dist, dist0,
                        dist_f, zi_d, dscale, stats)
    stats[4] += 1.0
    if adapt and stats[4] > 5.0 and na > 0:
        _learn(energy, uf, coef, theta, coef0, box, d_y, phi, P, Pphi, scale, dt, lam, excitation, outlier, p_max,
               stats, run, act, known, err, nd, gamma)
    _feedforward(r, u, hist_r, d_r, coef, gamma, dscale, dist, dist0, u_prev, dt)


ADAPTIVE_FF_KEYS = {
    "forgetting": Key("float", 0.9995, "RLS forgetting factor per sample (time constant dt / (1 - lambda))", 0.9, 1.0,
                      lo_open=True),
    "filter_hz": Key("float", 20.0, "low-pass filter of the regression signals, Hz (Butterworth)", 0.1, 1000.0),
    "filter_order": Key("int", 2, "order of the low-pass filter", 1, 8),
    "scale_hz": Key("float", 5.0, "frequency scaling the regressor's derivatives, (2 pi f)^-p, Hz", 0.01, 1000.0),
    "p0": Key("float", 1e-2, "initial covariance (times the identity) of the scaled coefficients", 0.0, 1e12,
              lo_open=True),
    "p_max": Key("float", 1.0, "largest covariance trace (kept below it)", 0.0, 1e12, lo_open=True),
    "excitation": Key("float", 1e-3, "no update while the regressor's energy is below this fraction of its mean "
                      "over the forgetting's memory", 0.0, 1.0),
    "outlier": Key("float", 8.0, "no update on an a-priori error beyond this many running standard deviations",
                   1.0, 1e6),
    "bound": Key("float", 0.5, "coefficients kept within this fraction of the largest initial coefficient of the "
                 "same order around the initial design", 0.0, 1e6),
    "start_s": Key("float", 0.5, "adaptation starts after this many seconds", 0.0, 1e6),
    "disturbances": Key("strlist", [], "plant monitors fed forward as measured disturbances, each learned with the "
                        "inverse (e.g. supply_pressure of the physical LBCB: the command that cancels a sagging "
                        "supply)"),
    "disturbance_scale": Key("float", 1.0, "scale of the disturbance regressors (their typical deviation)", 0.0, 1e12,
                             lo_open=True),
    "diverge": Key("float", 3.0, "watchdog: a window whose tracking error (relative to its target) is this many times "
                   "the best window's restores the best window's coefficients and freezes the adaptation (0: off)",
                   0.0, 1e6),
    "window_s": Key("float", 1.0, "length of the watchdog's windows, s", 0.01, 1e6),
    "adapt_dofs": Key("strlist", None, "the DOFs whose columns of the inverse are learned (default: those the "
                      "numerical substructure drives; the others carry only sensor noise and keep the initial design)",
                      optional=True),
}


class AdaptiveFeedforward:
    """The adaptive polynomial-matrix feedforward (module docstring). ``coef0`` (n, n, 4): the initial design.

    Attributes: ``coef`` (the feedforward in use), ``coef0``, ``stats`` (updates, quiet, outliers, covariance
    resets, samples, clipped coefficients) and :meth:`summary`.
    """

    name = "adaptive-ff"

    def __init__(self, coef0: np.ndarray, dt: float, *, dofs=None, forgetting: float = 0.9995, filter_hz: float = 20.0,
                 filter_order: int = 2, scale_hz: float = 5.0, p0: float = 1e-2, p_max: float = 1.0,
                 excitation: float = 1e-3, outlier: float = 8.0, bound: float = 0.5, start_s: float = 0.5,
                 adapt_dofs=None, disturbances=(), disturbance_scale: float = 1.0, diverge: float = 3.0,
                 window_s: float = 1.0, plant=None):
        from scipy import signal

        self.coef0 = np.ascontiguousarray(coef0, dtype=float)
        n = self.coef0.shape[0]
        if self.coef0.shape != (n, n, 4):
            raise ConfigError(f"adaptive-ff: the initial coefficients are {self.coef0.shape}, not (n, n, 4)")
        self.dt = float(dt)
        if not filter_hz < 0.5 / self.dt:
            raise ConfigError(f"compensation.adaptive-ff.filter_hz = {filter_hz:g} must be below the Nyquist "
                              f"frequency {0.5 / self.dt:g} Hz")
        self.dofs = _compensator_dofs(dofs, n, type(self).__name__)
        self.lam, self.p0, self.p_max = float(forgetting), float(p0), float(p_max)
        self.excitation, self.outlier = float(excitation), float(outlier)
        self.start = int(round(start_s / self.dt))
        self.sos = np.ascontiguousarray(signal.butter(filter_order, filter_hz, fs=1.0 / self.dt, output="sos"))
        w = 2 * np.pi * scale_hz
        self.scale = np.array([1.0, 1.0 / w, 1.0 / w**2, 1.0 / w**3])
        self.box = np.array([bound * np.max(np.abs(self.coef0[:, :, p])) for p in range(4)])
        self.theta0 = retard(self.coef0, self.dt) / self.scale[None, None, :]   # scaled: u = sum theta_p phi_p
        self.coef = self.coef0.copy()
        self.theta = self.theta0.copy()
        names = list(self.dofs.names)
        chosen = names if adapt_dofs is None else list(adapt_dofs)
        for d in chosen:
            if d not in names:
                raise ConfigError(f"compensation.adaptive-ff.adapt_dofs: no DOF named '{d}' (the setup's DOFs: "
                                  f"{', '.join(names)})")
        self.adapt_dofs = tuple(chosen)
        self._act = np.array([names.index(d) for d in chosen], dtype=np.int64)
        self._known = np.ones(n, dtype=np.bool_)
        self._known[self._act] = False
        self._err = np.zeros(n)
        self.disturbances = tuple(disturbances or ())
        self._plant = plant
        nd = len(self.disturbances)
        if nd and plant is None:
            raise ConfigError("compensation.adaptive-ff.disturbances needs the plant whose monitors they are")
        self._dist = np.zeros(nd)
        self._dist0, self._dist_f = np.zeros(nd), np.zeros(nd)
        self._zi_d = np.zeros((self.sos.shape[0], 2, nd))
        self.gamma = np.zeros((n, nd))
        self._dscale = np.full(nd, 1.0 / float(disturbance_scale))
        self._bind_disturbances()
        m = 4 * len(self._act) + nd
        self._zi_y = np.zeros((self.sos.shape[0], 2, n))
        self._zi_u = np.zeros((self.sos.shape[0], 2, n))
        self._yf, self._uf = np.zeros(n), np.zeros(n)
        self._hist_r, self._hist_y = np.zeros((5, n)), np.zeros((5, n))
        self._d_r, self._d_y = np.zeros((4, n)), np.zeros((4, n))
        self._phi, self._Pphi = np.zeros(m), np.zeros(m)
        self.P = np.eye(m) * self.p0
        self._u_prev = np.zeros(n)
        self.stats = np.zeros(7)
        self._run = np.zeros(3)
        self._k = 0
        self.diverge = float(diverge)
        self._window = max(1, int(round(window_s / self.dt)))
        self._win = np.zeros(2)
        self._init_watch()

    def _init_watch(self) -> None:
        self._win[:] = 0.0
        self._best, self._good, self._r2_max = np.inf, None, 0.0
        self._snap = (self.coef0.copy(), self.theta0.copy(), np.zeros_like(self.gamma))
        self._frozen = False
        self._bad = 0
        self.frozen_at_s = None
        self.tracking_windows = []

    def _bind_disturbances(self) -> None:
        """The plant monitors' arrays (fetched again at reset: preparing a run may give the plant new arrays)."""
        if not self.disturbances:
            return
        mons = self._plant.monitors() if callable(getattr(self._plant, "monitors", None)) else {}
        arrays = []
        for name in self.disturbances:
            if name not in mons:
                raise ConfigError(f"compensation.adaptive-ff.disturbances: the plant has no monitor '{name}' (it has: "
                                  f"{', '.join(mons) or 'none'})")
            a = np.asarray(mons[name].array).reshape(-1)
            arrays.append(a)
        self._dist_src = arrays
        self._dist = np.zeros(sum(a.size for a in arrays))
        self._dist0, self._dist_f = np.zeros(self._dist.size), np.zeros(self._dist.size)
        self._zi_d = np.zeros((self.sos.shape[0], 2, self._dist.size))
        self.gamma = np.zeros((len(self.dofs), self._dist.size))
        self._dscale = np.full(self._dist.size, self._dscale[0] if self._dscale.size else 1.0)

    def reset(self) -> None:
        self._bind_disturbances()
        self.coef[:] = self.coef0
        self.theta[:] = self.theta0
        for a in (self._zi_y, self._zi_u, self._yf, self._uf, self._hist_r, self._hist_y, self._d_r, self._d_y,
                  self._phi, self._Pphi, self._u_prev, self.stats, self._run):
            a[:] = 0.0
        self.P[:] = np.eye(self.P.shape[0]) * self.p0
        self._k = 0
        self._init_watch()

    def _watch(self) -> None:
        """The watchdog, once a window: the tracking error of the learned DOFs relative to their target over the
        window; windows with little motion (target energy below a tenth of the largest window's) are not judged.
        Two windows in a row ``diverge`` times worse than the best one restore the coefficients that ran the best window and
        freezes the adaptation."""
        e2, r2 = self._win[0], self._win[1]
        self._win[:] = 0.0
        snap_of_window, self._snap = self._snap, (self.coef.copy(), self.theta.copy(), self.gamma.copy())
        self._r2_max = max(self._r2_max, r2)
        if self._frozen or self.diverge <= 0.0 or r2 <= 0.0 or r2 < 0.1 * self._r2_max:
            return
        ratio = float(np.sqrt(e2 / r2))
        self.tracking_windows.append(ratio)
        if ratio < self._best:
            self._best, self._good = ratio, snap_of_window
        bad = ratio > self.diverge * self._best and self._good is not None
        self._bad = self._bad + 1 if bad else 0
        if self._bad >= 2:     # two windows in a row: a divergence, not one spike
            self.coef[:], self.theta[:], self.gamma[:] = self._good
            self._frozen = True
            self.stats[6] += 1.0
            self.frozen_at_s = self._k * self.dt

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        self._k += 1
        if self._k % self._window == 0:
            self._watch()
        if self.disturbances:
            o = 0
            for a in self._dist_src:
                self._dist[o:o + a.size] = a
                o += a.size
        _adapt_step(r, y, u, self._hist_r, self._d_r, self.coef, self.theta, self.coef0, self.box, self.sos,
                    self._zi_y, self._zi_u, self._yf, self._uf, self._hist_y, self._d_y, self._phi, self.P,
                    self._Pphi, self._u_prev, self.scale, self.dt, self.lam, self.excitation, self.outlier,
                    self.p_max, self._k > self.start and not self._frozen, self.stats, self._run, self._act, self._known, self._err,
                    self._dist, self._dist0, self._dist_f, self._zi_d, self.gamma, self._dscale, self._win)

    def summary(self) -> dict:
        """What the adaptation did: counts, and the learned change of the static and first-order coefficients."""
        s = self.stats
        return {"adapt_dofs": list(self.adapt_dofs), "updates": int(s[0]), "quiet_samples": int(s[1]), "outliers": int(s[2]), "covariance_clips": int(s[3]),
                "samples": int(s[4]), "clipped_coefficients": int(s[5]), "rollbacks": int(s[6]),
                "frozen_at_s": self.frozen_at_s,
                "coef0_abcd": self.coef0.copy(), "coef_abcd": self.coef.copy()}


def adaptive_ff_factory(options: dict, ctx):
    """Registry factory: the model-based feedforward of the plant model (the bare rig's, for the LBCB: its
    identified transfer functions) as the initial design, adapted online."""
    from ..plant.design_model import design_model
    from .model_based import model_based_compensator

    opts = check_options(ADAPTIVE_FF_KEYS, dict(options or {}), "compensation.adaptive-ff")
    ff, info = model_based_compensator("ff", ctx, design_model)
    if opts["adapt_dofs"] is None:
        driven = getattr(ctx.substructure, "driven", None)
        opts["adapt_dofs"] = list(driven) if driven else list(ctx.setup.dofs.names)
    comp = AdaptiveFeedforward(ff.coef, ctx.dt, dofs=ctx.setup.dofs, plant=ctx.plant, **opts)
    return comp, {**info, "mode": "adaptive-ff", "adaptive": {k: v for k, v in opts.items()}}
