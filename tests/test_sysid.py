"""System identification (thesis 5.3-5.6) and the design from data (6.3-6.5), against closed forms and known plants.

Spectra: white noise through known filters (H1 = truth, coherence 1 without noise and SNR/(1 + SNR) with output
noise, H2 unbiased by input noise, Hv between, MIMO H1 of a known 6x6 discrete system). Fits: the actuator models
(5.115)-(5.120) recovered from their exact FRFs and from estimated ones; the similarity transform (5.75) equal to the
plant model; the common-denominator fit. Realizations: (5.93) and the block-modal form against the transfer matrix;
balanced truncation within the bounds (5.109). End to end: the random test on the identified virtual LBCB (whose
truth is known exactly), the design from its data alone and the Chapter 7 test with that controller; the same on the
physical plant with the stiff rod (condition number, weakly observable u_z truncated, the 5x5 fit, the 5x5 design and
the Chapter 7 ordering with the steel column).
"""

import json

import h5py
import numpy as np
import pytest
from scipy import signal

from marths import sysid
from marths.control import design
from marths.control.compensators import controller_compensator
from marths.errors import ConfigError, DesignError
from marths.plant import load_actuator_models
from marths.platform import load_preset
from marths.procedures import identification as ident
from marths.procedures.design import design_from_sysid
from marths.plant.lbcb import build_plant
from marths.store.controller import load_controller
from marths.store.sysid import read_sysid

DT = 1e-3
FS = 1.0 / DT


@pytest.fixture(scope="module")
def platform():
    return load_preset()


@pytest.fixture(scope="module")
def J(platform):
    return platform.actuators.jacobian(np.zeros(6))


@pytest.fixture(scope="module")
def truth(J):
    return design.cartesian_plant(load_actuator_models(), J, DT)


def _white(n, m, seed=0):
    return np.random.default_rng(seed).standard_normal((n, m))


# --- spectra -------------------------------------------------------------------------------------------------------

def test_cross_spectral_matrix_is_scipy_csd():
    x, y = _white(6000, 2, 1), _white(6000, 3, 2)
    f, S = sysid.cross_spectral_matrix(y, x, FS, 512)
    sp = sysid.welch_spectra(x, y, FS, 512)
    for i in range(3):
        for j in range(2):
            f2, P = signal.csd(x[:, j], y[:, i], FS, nperseg=512)
            # measured <= 7.4e-16 of max |P|
            assert np.abs(S[:, i, j] - P).max() < 5e-15 * np.abs(P).max()
            assert np.abs(sp.Syx[:, i, j] - P).max() < 5e-15 * np.abs(P).max()
    assert np.allclose(f, f2)
    _, Pxx = signal.welch(x[:, 0], FS, nperseg=512)
    assert np.allclose(sp.Sxx[:, 0, 0].real, Pxx)


def _siso_case(noise_out=0.0, noise_in=0.0, n=200_000, seed=0):
    """White x through a 2nd-order discrete filter; measured x + m, y + n."""
    b, a = signal.butter(2, 40.0, fs=FS)
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    v = signal.lfilter(b, a, u)
    x = u + noise_in * rng.standard_normal(n)
    y = v + noise_out * rng.standard_normal(n)
    sp = sysid.welch_spectra(x, y, FS, 1024)
    _, H = signal.freqz(b, a, sp.f_hz, fs=FS)
    return sp, H


def test_h1_of_white_noise_through_a_known_filter_is_the_filter():
    sp, H = _siso_case()
    band = sp.band(1.0, 60.0)
    H1 = sysid.h1_siso(sp.Sxx[:, 0, 0], sp.Syx[:, 0, 0])
    assert np.max(np.abs(H1[band] / H[band] - 1)) < 5e-3      # leakage of 1024-sample Hann segments; measured 3.0e-3
    coh = sysid.ordinary_coherence(sp)[:, 0, 0]
    assert np.min(coh[band]) > 0.999         # noise-free: linear, coherence 1 (5.52); measured 0.99928 (leakage)
    assert np.allclose(sysid.h1(sp)[:, 0, 0], H1)


def test_coherence_with_output_noise_is_the_snr_formula():
    """y = h*x + n with white n: gamma^2 = S_vv / (S_vv + S_nn) = SNR / (1 + SNR) (5.52), (5.54); H1 unbiased."""
    sigma_n = 0.3
    sp, H = _siso_case(noise_out=sigma_n)
    band = sp.band(1.0, 60.0)
    snr = np.abs(H[band]) ** 2 * 1.0 / sigma_n**2           # both white: PSD ratio = variance ratio
    coh = sysid.ordinary_coherence(sp)[band, 0, 0]
    dev = coh - snr / (1 + snr)
    # statistical bounds (seeded): the deviation's std over the lines is 0.0100 (measured), its mean's 0.0013
    assert abs(np.mean(dev)) < 0.003                          # unbiased over the band; measured -1.6e-4
    assert np.max(np.abs(dev)) < 0.06                         # ~4 standard deviations of 195 averages at 0.7;
    #                                                           measured 0.029
    H1 = sysid.h1(sp)[band, 0, 0]
    # measured: mean |H1/H| - 1 = 1.3e-3, max |H1/H - 1| = 0.043
    assert abs(np.mean(np.abs(H1 / H[band])) - 1) < 0.005 and np.max(np.abs(H1 / H[band] - 1)) < 0.05
    Snn, _ = sysid.noise_spectra(sp)                        # (1 - gamma^2) S_yy = S_nn (5.54)
    assert np.mean(Snn[band, 0]) == pytest.approx(2 * sigma_n**2 / FS, rel=0.02)   # measured -0.76 %


def test_h2_is_unbiased_by_input_noise_and_hv_lies_between():
    """Input noise m: H1 = H S_uu / (S_uu + S_mm) is biased low, H2 = S_yy / S_xy is not (5.49); |H1| <= |Hv| <= |H2|
    (5.50)-(5.51), for the SISO formula and the MIMO total-least-squares estimate."""
    sigma_m = 0.5
    sp, H = _siso_case(noise_in=sigma_m, noise_out=0.05)
    band = sp.band(1.0, 40.0)
    H1 = sysid.h1(sp)[band, 0, 0]
    H2 = sysid.h2(sp)[band, 0, 0]
    Hv = sysid.hv_siso(sp.Sxx[band, 0, 0], sp.Syy[band, 0, 0], sp.Syx[band, 0, 0])
    Htls = sysid.hv(sp)[band, 0, 0]
    # measured: H2 mean +0.46 %, max 0.056; H1's mean within 0.17 % of 1/(1 + sigma_m^2), max 0.044
    assert abs(np.mean(np.abs(H2 / H[band])) - 1) < 0.01 and np.max(np.abs(H2 / H[band] - 1)) < 0.1
    assert np.mean(np.abs(H1 / H[band])) == pytest.approx(1 / (1 + sigma_m**2), rel=0.005)
    assert np.max(np.abs(np.abs(H1 / H[band]) * (1 + sigma_m**2) - 1)) < 0.1
    assert np.all(np.abs(H1) <= np.abs(Hv)) and np.all(np.abs(Hv) <= np.abs(H2))
    assert np.all(np.abs(H1) <= np.abs(Htls) * (1 + 1e-9)) and np.all(np.abs(Htls) <= np.abs(H2) * (1 + 1e-9))
    assert np.allclose(np.angle(Hv), np.angle(H1))


def _mimo_case(truth, n=120_000, noise=0.0, seed=3):
    rng = np.random.default_rng(seed)
    M = np.eye(6) + 0.3 * rng.standard_normal((6, 6))        # correlated, full-rank inputs
    u = rng.standard_normal((n, 6)) @ M.T * np.array([1, 1, 1, np.pi / 180, np.pi / 180, np.pi / 180])  # mm, 1 deg
    _, y, _ = signal.dlsim((truth.A, truth.B, truth.C, truth.D, DT), u)
    y = y + noise * rng.standard_normal(y.shape)
    return u, y


def test_mimo_h1_recovers_a_known_6x6_discrete_system(truth):
    """Correlated white inputs (mm and deg) through the Cartesian plant (5.75): H1 (5.64) is the plant."""
    u, y = _mimo_case(truth)
    d = sysid.estimate_delay(u, y, FS, 4096)
    assert 15 <= d <= 20                                     # the actuators' group delay, ~17 ms
    sp = sysid.welch_spectra(u, y, FS, 4096, delay_samples=d)
    band = sp.band(0.5, 20.0)
    G = truth.freqresp(sp.f_hz[band])
    e = sysid.entry_errors(sysid.h1(sp)[band], G, 0.1)
    assert e["max_rel_matrix"] < 0.03 and e["max_rel_diag"] < 0.02   # measured 0.025 and 0.0089 (the delay: 18)
    mc = sysid.multiple_coherence(sp)[band]
    assert mc.min() > 0.999                                            # measured 0.99975
    assert np.allclose(mc, sysid.multiple_coherence_det(sp)[band], rtol=0, atol=1e-14)   # (5.67); measured 6.7e-16
    # noise-free: H2 and the TLS Hv agree with H1 (measured 7.7e-4 and 7.3e-3)
    for est in (sysid.h2, sysid.hv):
        assert np.max(np.abs(sysid.scale_frf(est(sp)[band] - sysid.h1(sp)[band]))) < 0.01
    # without the time alignment the leakage error is larger, but the estimate is still the plant
    sp0 = sysid.welch_spectra(u, y, FS, 4096)
    e0 = sysid.entry_errors(sysid.h1(sp0)[band], G, 0.1)
    assert e["max_rel_matrix"] < e0["max_rel_matrix"] < 0.06   # measured 0.049


def test_singular_values_condition_number_and_truncation(truth):
    f = np.linspace(0.5, 20, 40)
    G = truth.freqresp(f)
    D = np.array([np.diag([1.0, 2.0, 4.0]) for _ in f])
    assert np.allclose(sysid.singular_values(D), [4.0, 2.0, 1.0])
    assert np.allclose(sysid.condition_number(D), 4.0)
    gs = sysid.scale_frf(G)
    assert np.allclose(sysid.scale_frf(gs, inverse=True), G)
    assert sysid.condition_number(gs).max() < 2.0           # the identified plant is well conditioned; measured 1.895
    weak = G.copy()
    weak[:, 2, :] *= 1e-5                                   # u_z barely observable (specimen's axial stiffness)
    t = sysid.truncation(weak, "auto", 1e3)
    assert t["keep"] == [0, 1, 3, 4, 5] and t["dropped"] == ["uz"]
    # measured 1.3e5 before, 1.84 after (the bare plant's 1.9)
    assert t["condition_max_before"] > 1e3 and t["condition_max_after"] < 3.0
    assert sysid.truncation(G, "auto")["keep"] == list(range(6))
    assert sysid.truncate(G, [0, 1]).shape == (40, 2, 2)


# --- excitation ----------------------------------------------------------------------------------------------------

def test_band_limited_random_signals(platform):
    U = sysid.band_limited_random(60.0, DT, 25.0, [0.2, 0.3, 0.4, 0.1, 0.2, 0.3], seed=4)
    assert U.shape == (60000, 6)
    mid = U[5000:-5000]
    # statistical: 25 Hz over 50 s is ~2500 independent samples, a std's sampling error 1.4 %; measured 0.68 %
    assert np.allclose(np.std(mid, axis=0), [0.2, 0.3, 0.4] + list(np.radians([0.1, 0.2, 0.3])), rtol=0.05)
    assert np.all(np.abs(U[0]) < 1e-12) and np.all(np.abs(U[-1]) < 1e-12)   # faded in and out
    C = np.corrcoef(mid.T)
    assert np.max(np.abs(C - np.eye(6))) < 0.05             # mutually uncorrelated (sampling std 0.02; measured 0.025)
    f, P = signal.welch(U[:, 0], FS, nperseg=2048)
    assert P[f > 40].sum() < 1e-7 * P.sum()                 # band-limited at 25 Hz; measured 2.0e-8
    assert np.array_equal(U, sysid.band_limited_random(60.0, DT, 25.0, [0.2, 0.3, 0.4, 0.1, 0.2, 0.3], seed=4))
    cap = sysid.check_capacities(U, platform, DT)
    assert 0 < cap["stroke_utilisation"] < 0.2 and 0 < cap["velocity_utilisation"] < 1


def test_capacity_check_names_the_actuator_the_limit_and_the_dof(platform):
    U = sysid.band_limited_random(10.0, DT, 25.0, [0, 0, 12.0, 0, 0, 0], seed=1)
    with pytest.raises(ConfigError, match=r"actuator Z\d stroke .* outside its limit \[-25.40, 25.40\] mm.* uz"):
        sysid.check_capacities(U, platform, DT)
    U = sysid.band_limited_random(10.0, DT, 25.0, [3.0, 0, 0, 0, 0, 0], seed=1)
    with pytest.raises(ConfigError, match=r"actuator X\d velocity .* exceeds its capacity 350.0 mm/s.* ux"):
        sysid.check_capacities(U, platform, DT)
    with pytest.raises(ConfigError, match="cutoff"):
        sysid.band_limited_random(10.0, DT, 600.0)
    with pytest.raises(ConfigError, match="unknown DOF"):
        sysid.rms_vector({"uw": 1.0})
    assert np.allclose(sysid.rms_vector({"rx_deg": 1.0, "ux": 0.3})[[0, 3]], [0.3, np.radians(1.0)])


def test_multisine_and_chirp_options(platform):
    U = sysid.multisine(40.96, DT, 25.0, None, seed=2, period_samples=1024, periods_per_block=4, taper_s=0.0)
    assert U.shape == (40960, 6)
    seg = U[1024:2048, 0]
    F = np.abs(np.fft.rfft(seg))
    f = np.fft.rfftfreq(1024, DT)
    assert F[f > 26].max() < 1e-12 * F.max()                # lines only in the band (inside a block); measured 2e-16
    assert np.allclose(U[1024:2048], U[2048:3072])          # periodic within a block
    assert not np.allclose(U[0:1024], U[4096 + 1024:4096 + 2048])  # a new realization in the next block
    sysid.check_capacities(U, platform, DT)                 # crossfades: no velocity jump at block edges
    C = sysid.chirp_sequence(12.0, DT, 25.0, None, sweep_samples=2000)
    slot = len(C) // 6
    for j in range(6):
        active = np.flatnonzero(np.any(np.abs(C[j * slot:(j + 1) * slot]) > 0, axis=0))
        assert list(active) == [j]                          # one DOF at a time
    sysid.check_capacities(C, platform, DT)


# --- fits ----------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("model", load_actuator_models(), ids=lambda m: m.name)
def test_siso_fit_recovers_the_actuator_coefficients_from_exact_frfs(model):
    f = np.linspace(0.25, 25, 100)
    # measured: coefficients to <= 1.3e-15, the DC gain to 6.7e-16
    fc = sysid.fit_siso(f, model.freqresp(f), None, 0, 3)                           # continuous FRF
    assert fc.coefficient_errors(model.num, model.den)["max_abs"] < 1e-13
    H = sysid.siso_response(model.num, model.den, f, DT)                             # sampled: its ZOH equivalent
    fd = sysid.fit_siso(f, H, None, 0, 3, dt=DT)
    assert fd.coefficient_errors(model.num, model.den)["max_abs"] < 1e-13
    assert fd.stable and fd.dc_gain == pytest.approx(model.dc_gain, rel=1e-13)
    # fitting the sampled FRF as if it were continuous would be biased by the half sample of delay (measured
    # 0.134-0.144 for the six actuators)
    biased = sysid.fit_siso(f, H, None, 0, 3)
    assert biased.coefficient_errors(model.num, model.den)["max_abs"] > 0.1


def test_siso_fit_recovers_the_actuator_coefficients_from_estimated_frfs():
    """(5.115) through noisy sampled data: H1 estimate, coherence-weighted fit of the ZOH model (measured: the
    coefficients within 0.13 %, 0.029 dB, 0.14 deg)."""
    m = load_actuator_models()[0]
    A, B, C, D = m.discrete(DT)
    rng = np.random.default_rng(7)
    q = sysid.band_limited_random(120.0, DT, 25.0, [1.0, 0, 0, 0, 0, 0], seed=7)[:, 0]
    _, s, _ = signal.dlsim((A, B[:, None], C[None, :], np.array([[D]]), DT), q)
    s = s[:, 0] + 0.009 * rng.standard_normal(len(q))
    d = sysid.estimate_delay(q, s, FS)
    sp = sysid.welch_spectra(q, s, FS, 4096, delay_samples=d)
    H = sysid.h1(sp)[:, 0, 0]
    coh = sysid.ordinary_coherence(sp)[:, 0, 0]
    fit = sysid.fit_siso(sp.f_hz, H, coh, 0, 3, dt=DT, band_hz=(0.1, 25.0))
    err = fit.coefficient_errors(m.num, m.den)
    assert err["max_abs"] < 0.004
    assert fit.mag_error_db < 0.1 and fit.phase_error_deg < 0.5


def test_similarity_transform_model_is_the_cartesian_plant(J, truth):
    """G0 = J^-1 diag(G_i) J (5.75) in pole-residue form, compared through its ZOH equivalent, is design's plant;
    its residues have rank one; N(s)/d(s) of (5.76)-(5.77) reproduce it."""
    models = load_actuator_models()
    P0, R0 = sysid.similarity_model(models, J)
    assert len(P0) == 18
    f = np.linspace(0.2, 40, 60)
    assert np.allclose(sysid.pole_residue_response(P0, R0, f, DT), truth.freqresp(f), rtol=0, atol=2e-12)  # 3.9e-13
    assert all(np.linalg.matrix_rank(R, tol=1e-9 * np.abs(R).max()) == 1 for R in R0)
    fit = sysid.MimoFit(P0, R0, list(range(6)), DT, f, None, None, P0, R0)
    s = 2j * np.pi * f
    Nd = np.einsum("ijk,fk->fij", fit.numerator(), s[:, None] ** np.arange(17, -1, -1)) / \
        np.polyval(fit.denominator(), s)[:, None, None]
    resp = fit.response(f, discrete=False)
    assert np.abs(Nd - resp).max() < 5e-12 * np.abs(resp).max()   # measured 7.9e-13 (degree-17 polynomials)
    # with the kinematic constraint (5.121)-(5.123): Jbar = J T, 5x5 model of the kept DOFs
    Pk, Rk = sysid.similarity_model(models, J, [0, 1, 3, 4, 5])
    assert Rk.shape == (18, 5, 5)


def test_common_denominator_fit_from_exact_data_with_perturbed_start(J, truth):
    models = load_actuator_models()
    P0, R0 = sysid.similarity_model(models, J)
    n_real = int(np.sum(np.abs(P0.imag) < 1e-9))
    up = P0[n_real:n_real + 6]
    P1 = np.concatenate([P0[:n_real].real * 1.05, up * (1.03 + 0.02j), np.conj(up * (1.03 + 0.02j))])
    f = np.arange(1, 103) * 0.244
    H = truth.freqresp(f)
    fit = sysid.fit_mimo(f, H, np.ones((len(f), 6)), P1, None, None, DT)
    e = sysid.entry_errors(fit.response(f), H, 0.1)
    assert e["max_rel_matrix"] < 5e-7 and fit.stable and fit.n_poles == 18   # measured 1.1e-7


# --- realizations --------------------------------------------------------------------------------------------------

def test_block_controllable_realization_matches_the_transfer_matrix():
    """(5.93) of G(s) = N(s)/d(s) + D with a 3rd-degree d and a 2x3 N: n m = 9 states, same response."""
    den = np.poly([-2.0, -3.0 + 4j, -3.0 - 4j]).real
    rng = np.random.default_rng(0)
    num = rng.standard_normal((2, 3, 3))
    Dm = rng.standard_normal((2, 3))
    A, B, C, D = sysid.common_denominator_realization(den, num, Dm)
    assert A.shape == (9, 9)
    f = np.linspace(0.0, 3.0, 25)
    s = 2j * np.pi * f
    G = np.einsum("ijk,fk->fij", num, s[:, None] ** np.arange(2, -1, -1)) / np.polyval(den, s)[:, None, None] + Dm
    assert np.allclose(sysid.continuous_freqresp(A, B, C, D, f), G, rtol=0, atol=5e-15 * np.abs(G).max())  # 4.2e-16
    assert sysid.is_stable(A)
    # the minimal realization of this generic N has degree <= 9 (6, measured), and the same response
    Am, Bm, Cm, Dmin = sysid.minimal_realization(A, B, C, D)
    assert Am.shape[0] <= 9
    assert np.allclose(sysid.continuous_freqresp(Am, Bm, Cm, Dmin, f), G, rtol=0, atol=2e-14)   # measured 2.9e-15


def test_pole_residue_realization_and_minimal_realization(J):
    models = load_actuator_models()
    P0, R0 = sysid.similarity_model(models, J)
    A, B, C, D = sysid.pole_residue_realization(P0, R0)
    assert A.shape == (108, 108)                            # n m, as the block CCF (5.93)
    f = np.linspace(0.1, 50, 40)
    # measured 6.9e-14
    assert np.allclose(sysid.continuous_freqresp(A, B, C, D, f), sysid.pole_residue_response(P0, R0, f), rtol=0,
                       atol=3e-13)
    hsv = sysid.hankel_singular_values(A, B, C)
    assert np.sum(hsv > 1e-6 * hsv[0]) == 18                # rank-one residues: 18 states are minimal
    assert hsv[18] < 1e-6 * hsv[0] and hsv[17] > 1e-4 * hsv[0]   # measured 6.1e-8 and 7.3e-4: the gap
    Am, Bm, Cm, Dm = sysid.minimal_realization(A, B, C, D)
    assert Am.shape == (18, 18)
    assert np.allclose(sysid.continuous_freqresp(Am, Bm, Cm, Dm, f), sysid.continuous_freqresp(A, B, C, D, f),
                       rtol=0, atol=2e-10)   # measured 4.2e-11
    # Hankel singular values do not depend on the state basis
    T = np.random.default_rng(0).standard_normal((108, 108)) + 10 * np.eye(108)
    Ti = np.linalg.inv(T)
    assert np.allclose(sysid.hankel_singular_values(Ti @ A @ T, Ti @ B, C @ T)[:18], hsv[:18], rtol=5e-7)  # 1.2e-7


def test_balanced_truncation_error_lies_within_the_bounds():
    """sigma_{r+1} <= ||G - G_r||_inf <= 2 sum_{i>r} sigma_i (5.109), H-infinity norm on a dense grid."""
    rng = np.random.default_rng(5)
    n = 12
    poles = -np.geomspace(0.5, 60.0, n)
    V = rng.standard_normal((n, n))
    A = V @ np.diag(poles) @ np.linalg.inv(V)
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((3, n))
    D = np.zeros((3, 2))
    f = np.concatenate([[0.0], np.geomspace(1e-3, 1e3, 4000)])
    for r in (2, 5, 8):
        bt = sysid.balanced_truncation(A, B, C, D, order=r)
        assert sysid.is_stable(bt.A)
        err = sysid.hinf_norm_estimate(np.block([[A, np.zeros((n, r))], [np.zeros((r, n)), bt.A]]),
                                       np.vstack([B, bt.B]), np.hstack([C, -bt.C]), D, f)
        assert bt.lower_bound * (1 - 1e-3) <= err <= bt.upper_bound
        assert bt.lower_bound == pytest.approx(bt.hsv[r]) and bt.upper_bound == pytest.approx(2 * bt.hsv[r:].sum())
    assert sysid.balanced_truncation(A, B, C, D, tol=1e-6).upper_bound <= 1e-6


# --- the identification test on the identified virtual LBCB ---------------------------------------------------------

@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    out = tmp_path_factory.mktemp("sysid")
    return ident.identify({"output": {"dir": str(out)}}, output=out / "sysid.h5")   # defaults: 300 s, seed 0


def test_identified_frf_matches_the_truth(identified, truth):
    """Up to 20 Hz: every FRF entry at least -20 dB below the principal gain within 2 % and 2 deg of the truth (the
    issue's criterion; measured 1.74 % and 0.93 deg), the matrix within 1.5 % (mm and deg; measured 0.51 %), the
    diagonal within 1 % (measured 0.29 %), the multiple coherence above 0.999 (measured 0.99955), the condition number
    below 2 (measured 1.891)."""
    r = identified
    band = r.cartesian.band(0.1, 20.0)
    G = truth.freqresp(r.f_hz[band])
    e = sysid.entry_errors(r.H1[band], G, 0.1)
    assert 100 * (10 ** (e["max_mag_db"] / 20) - 1) < 2.0
    assert e["max_phase_deg"] < 2.0
    assert e["max_rel_matrix"] < 0.015 and e["max_rel_diag"] < 0.01
    assert r.summary["min_multiple_coherence_0_20hz"] > 0.999
    assert r.summary["condition_number_max"] < 2.0
    assert r.keep == list(range(6))


def test_identified_models_recover_the_truth(identified, truth):
    r = identified
    # SISO fits of the actuator FRFs: the coefficients of (5.115)-(5.120) within 2 %
    # (measured: 0.16 % at most, X1)
    for fit, m in zip(r.siso, load_actuator_models()):
        assert fit.coefficient_errors(m.num, m.den)["max_abs"] < 0.005
    # MIMO fit and its reduced realization (measured 0.135 dB, 0.89 deg; H-infinity bounds 3.6e-5 .. 3.0e-4)
    assert r.mimo.n_poles == 18 and r.mimo.stable
    assert r.summary["fit"]["max_mag_error_db"] < 0.2 and r.summary["fit"]["max_phase_error_deg"] < 2.0
    bt = r.reduced
    assert bt.order == 18 and bt.n_full == 108
    rep = r.report["realization"]
    assert bt.lower_bound <= rep["hinf_error_estimate"] * (1 + 1e-6) and rep["hinf_error_estimate"] <= bt.upper_bound
    assert bt.upper_bound < 1e-3
    assert r.model.n_states == 18 and np.max(np.abs(np.linalg.eigvals(r.model.A))) < 1
    band = r.cartesian.band(0.1, 20.0)
    e = sysid.entry_errors(r.model.freqresp(r.f_hz[band]), truth.freqresp(r.f_hz[band]), 0.1)
    assert e["max_rel_matrix"] < 0.004   # measured 0.00115


def test_identification_file_and_figures(identified):
    r = identified
    assert set(r.summary) == {"min_multiple_coherence_0_20hz", "condition_number_max", "fit", "output"}
    assert set(r.summary["fit"]) == {"max_mag_error_db", "max_phase_error_deg"}
    json.dumps(r.summary)
    json.dumps(r.report)
    s = read_sysid(r.output)
    assert s["summary"] == json.loads(json.dumps(r.summary))
    assert np.allclose(s["H1"], r.H1) and s["keep"] == r.keep
    assert np.allclose(s["model"].A, r.model.A) and s["dt"] == DT
    assert np.allclose(sysid.h1(s["cartesian"]), r.H1)          # the stored spectra give back the FRF
    with h5py.File(r.output) as h5:
        assert h5["data/command"].shape == (301_000, 6)          # 300 s and the 1 s settling
        assert h5["models/mimo/denominator"].shape == (19,)
        assert h5["models/mimo/numerator"].shape == (6, 6, 18)
    names = {p.name for p in r.figures}
    assert names == {f"sysid_{k}.png" for k in ("frf_mag", "frf_phase", "coherence", "singular_values", "actuators",
                                                  "hsv")}
    assert all(p.stat().st_size > 10_000 for p in r.figures)


# --- design from data and the Chapter 7 test --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def designed(identified):
    return design_from_sysid(identified.output)


def test_design_from_data(designed, identified):
    d = designed
    assert set(d.summary) == {"closed_loop_stable", "ff_tracking_bandwidth_hz", "output"}
    assert d.summary["closed_loop_stable"] is True
    # measured: bandwidth 27.0 Hz, fit error 0.0126, finite-difference error 0.034, spectral radii 0.957
    assert d.summary["ff_tracking_bandwidth_hz"] > 20.0
    assert d.report["ff_fit_error"] < 0.03 and d.report["ff_fd_error"] < 0.07
    assert d.lqg.spectral_radius < 1 and d.report["closed_loop_spectral_radius_full_model"] < 1
    # the feedforward from the data is close to the one designed from the known model
    J = load_preset().actuators.jacobian(np.zeros(6))
    ff_model = design.design_feedforward(design.cartesian_plant(load_actuator_models(), J, DT))
    f = np.linspace(0.5, 20, 40)
    Kd = sysid.scale_frf(design.polynomial_response(d.coef, f))
    Km = sysid.scale_frf(design.polynomial_response(ff_model.coef, f))
    assert np.max(np.linalg.norm(Kd - Km, 2, axis=(1, 2)) / np.linalg.norm(Km, 2, axis=(1, 2))) < 0.012  # 0.0040
    coef, (A, B, C), meta = load_controller(d.output)
    assert coef.shape == (6, 6, 4) and np.allclose(coef, d.coef) and meta["dt"] == DT
    assert A.shape == (78, 78) and B.shape == (78, 6) and C.shape == (6, 78)
    assert {p.name for p in d.figures} == {"sysid_controller_sensitivity.png", "sysid_controller_inverse.png"}


def test_chapter7_with_the_controller_designed_from_data(designed):
    """El Centro 10 %, 20 s: NPAE(none) > NPAE(ff), ff+fb as ff, no abort (the ordering of Tables 7.2/7.3;
    measured 23.20 / 0.81 / 0.81 %)."""
    npae = {}
    for mode in ("none", "ff", "ff+fb"):
        r = ident.run_with_controller(designed.output, mode, overrides={"record": {"duration": 20.0}})
        assert not r["aborted"]
        npae[mode] = r["summary"]["metrics"]["ux"]["npae_pct"]
    assert npae["none"] > 20.0
    assert npae["ff"] < 1.6 and npae["ff+fb"] < 1.6
    assert npae["none"] > 5 * npae["ff"]     # physical statement (thesis 27.18 vs 5.28 %)
    with pytest.raises(ConfigError, match="dt"):
        controller_compensator(designed.output, "ff", dt=2e-3)


def test_ltr_knob_makes_the_regulator_act(identified):
    gentle = design_from_sysid(identified.output, write=False)
    strong = design_from_sysid(identified.output, ltr_q=0.01, write=False)
    f = gentle.sensitivity["f_hz"]
    k = np.argmin(np.abs(f - 1.0))
    assert gentle.sensitivity["S_o"][k] > 0.95                                   # measured 1.024
    assert strong.sensitivity["S_o"][k] < gentle.sensitivity["S_o"][k] - 0.05    # measured 0.889
    assert strong.summary["closed_loop_stable"]


# --- refusals and the truncation path --------------------------------------------------------------------------------

class _WrappedPlant:
    """A plant behind the virtual LBCB: stroke commands mapped by ``transform`` and/or delayed by ``delay`` steps."""

    def __init__(self, inner, transform=None, delay=0):
        self.inner, self.transform, self.delay = inner, transform, int(delay)
        self.dt, self.lvdt, self.sensors, self.load_cells = inner.dt, inner.lvdt, inner.sensors, inner.load_cells
        self.actuators, self.sensor_channels = inner.actuators, inner.sensor_channels
        self.load_cell_channels = inner.load_cell_channels
        self.pose = inner.pose
        self._buf = np.zeros((self.delay + 1, len(inner.lvdt)))

    def reset(self):
        self.inner.reset()
        self._buf[:] = 0.0

    def step(self, q):
        q = np.asarray(q, float)
        if self.transform is not None:
            q = self.transform @ q
        if self.delay:
            self._buf = np.roll(self._buf, 1, axis=0)
            self._buf[0] = q
            q = self._buf[-1]
        self.inner.step(q)


def test_a_plant_with_a_pure_delay_gets_no_feedforward(tmp_path):
    """10 ms of dead time: the inverse needs more lead than a causal cubic with backward differences can give."""
    def factory(cfg, platform, dt):
        return _WrappedPlant(build_plant(cfg, platform), delay=10)

    r = ident.identify({"output": {"dir": str(tmp_path)}}, duration=30.0, plant_factory=factory, figures=False,
                       store_data=False)
    assert r.truth is None and r.report["truth"] is None
    with pytest.raises(DesignError, match="non-causal beyond the finite-difference approximation"):
        design_from_sysid(r.output, write=False)


def test_weakly_observable_uz_is_truncated_and_condensed(tmp_path, J):
    """A stiff axial specimen: commanded u_z barely moves the platform. The FRF is ill-conditioned, u_z is truncated
    (5.6.3), the MIMO model is 5x5 from Jbar = J T (5.121)-(5.123), the feedforward is condensed (6.17)-(6.18)."""
    P = np.eye(6)
    P[2, 2] = 1e-4

    def factory(cfg, platform, dt):
        return _WrappedPlant(build_plant(cfg, platform), transform=J @ P @ np.linalg.inv(J))

    r = ident.identify({"output": {"dir": str(tmp_path)}}, duration=60.0, plant_factory=factory, figures=False,
                       store_data=False)
    assert r.summary["condition_number_max"] > 1e3      # measured 5367
    assert r.keep == [0, 1, 3, 4, 5] and r.report["truncation"]["condition_max_after"] < 3   # measured 1.83
    assert r.mimo.residues.shape == (18, 5, 5)
    assert np.all(r.model.B[:, 2] == 0) and np.all(r.model.C[2] == 0)
    assert np.min(r.multiple_coherence[r.cartesian.band(0.1, 20.0), 2]) < 0.99   # u_z: mostly noise; measured 0.974
    d = design_from_sysid(r.output, write=False)
    assert d.keep == [0, 1, 3, 4, 5] and d.summary["closed_loop_stable"]
    assert np.all(d.coef[2] == 0) and np.all(d.coef[:, 2] == 0)
    assert d.summary["ff_tracking_bandwidth_hz"] > 20.0   # measured 26.3 Hz


def test_unavailable_plants_and_files_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="steel-column"):       # the identified plant has no yielding column
        ident.identify(specimen="steel-column", write=False)
    with pytest.raises(ConfigError, match="not allowed"):
        ident.identify(plant="hardware", write=False)
    with pytest.raises(ConfigError, match="not found"):
        design_from_sysid(tmp_path / "missing.h5")
    bad = tmp_path / "other.h5"
    with h5py.File(bad, "w") as h5:
        h5.attrs["kind"] = "something else"
    with pytest.raises(ConfigError, match="not an identification file"):
        design_from_sysid(bad)
    with pytest.raises(ConfigError, match="not a controller file"):
        load_controller(bad)


# --- the physical plant (servo-hydraulics, rigid platform, stiff rod): issue 6 ---------------------------------------

@pytest.fixture(scope="module")
def physical(tmp_path_factory):
    out = tmp_path_factory.mktemp("sysid_physical")
    return ident.identify({"output": {"dir": str(out)}}, output=out / "sysid_physical.h5", plant="physical",
                          specimen="linear", figures=False, store_data=False)   # defaults: 300 s, seed 0


def test_physical_plant_with_the_stiff_rod_is_ill_conditioned_and_uz_weakly_observable(physical, identified):
    """Figures 5.13-5.16: with the rod (EA/L = 346 kN/mm) the condition number grows from ~1.9 (identified plant,
    physical bare platform) to > 10 at every line, the weak singular direction is u_z in and out, u_z's multiple
    coherence drops, and the truncation drops u_z, after which the condition number is that of the bare platform."""
    from marths.plant.physical import build_physical_plant

    r = physical
    t = r.report["truncation"]
    band = r.cartesian.band(0.1, 20.0)
    deg = np.array([1.0, 1.0, 1.0, 180 / np.pi, 180 / np.pi, 180 / np.pi])
    cond = np.linalg.cond(r.H1[band] * deg[None, :, None] / deg[None, None, :])   # numpy, mm and deg by hand
    # measured 13.1 to 17.8 (the identified plant's 1.89, the bare physical platform's 1.87)
    assert cond.min() > 10.0 and r.summary["condition_number_max"] == pytest.approx(cond.max(), rel=1e-10)
    assert r.summary["condition_number_max"] > 5 * identified.summary["condition_number_max"]
    Hb = build_physical_plant(load_preset(), "none").linearize().cartesian(r.f_hz[band])   # bare platform
    assert np.linalg.cond(Hb * deg[None, :, None] / deg[None, None, :]).max() < 3.0
    # u_z is the weakly observable DOF: its command and its measurement span the smallest singular value
    assert t["weakest_dof"] == "uz"
    # measured: shares 0.983 (input) and 0.9994 (output); |H_zz| up to 0.080; multiple coherence u_z 0.687, the
    # others >= 0.970; condition number after the truncation 1.88
    assert t["weakest_dof_input_share"] > 0.9 and t["weakest_dof_output_share"] > 0.9
    assert t["uz_share_of_weak_direction_min"]["output"] > 0.9
    assert np.max(np.abs(r.H1[band, 2, 2])) < 0.1                      # the -20 dB drop of Section 5.6.2
    mc = r.report["min_multiple_coherence_per_dof"]
    assert mc["uz"] < 0.9 and min(mc[k] for k in ("ux", "uy", "rx", "ry", "rz")) > 0.95
    assert r.keep == [0, 1, 3, 4, 5] and t["dropped"] == ["uz"] and t["condition_max_after"] < 3.0
    # the defaults that switched: u_z excited at 0.05 mm (Z load cells well below the 7.8 kN retracting capacity),
    # 2048-sample segments (the valves make ~3 % of the output power incoherent at any amplitude)
    assert r.report["excitation"]["rms"] == list(ident.PHYSICAL_RMS)
    assert max(r.report["capacity"]["load_cell_peak_kN"][3:]) < 5.0    # measured 4.28 kN
    assert r.report["welch"]["nperseg"] == 2048 and r.report["welch"]["n_averages"] > 280   # 291
    assert identified.report["welch"]["nperseg"] == 4096 and identified.keep == list(range(6))


def test_physical_plant_truncated_model_fits_its_data(physical):
    """Section 5.6.5: the 5x5 model of the kept DOFs (18 poles, started from the similarity transform with
    Jbar = J T) fits its data within 1.5 dB and 10 deg up to 15 Hz, every significant entry (the identification's
    criterion; measured 1.02 dB, ux<-ry, and 6.5 deg, uy<-rx); the diagonal, recomputed here with numpy, within
    0.5 dB and 3 deg (measured 0.14 dB and 0.94 deg, ux<-ux)."""
    r = physical
    assert r.mimo.dofs == [0, 1, 3, 4, 5] and r.mimo.residues.shape == (18, 5, 5) and r.mimo.stable
    e = r.report["mimo"]["fit_error_0_15hz"]
    assert e["max_mag_error_db"] < 1.5 and e["max_phase_error_deg"] < 10.0
    entries = e["entries"]
    assert {"ux<-ux", "uy<-uy", "rx<-rx", "ry<-ry", "rz<-rz", "ux<-ry", "uy<-rx"} <= set(entries)
    assert all(db < 1.5 and deg < 10.0 for db, deg in entries.values())
    b = r.cartesian.band(0.1, 15.0)
    keep = r.keep
    ratio = np.einsum("kii->ki", r.mimo.response(r.f_hz[b])) / np.einsum("kii->ki", r.H1[b][:, keep][:, :, keep])
    assert np.abs(20 * np.log10(np.abs(ratio))).max() < 0.5 and np.abs(np.degrees(np.angle(ratio))).max() < 3.0
    # the similarity model misses the couplings: measured 10.3 dB; the reduced model 1.02 dB
    assert r.report["mimo"]["initial_error"]["max_mag_error_db"] > 3.0
    assert r.report["mimo"]["reduced_model_error"]["max_mag_error_db"] < 1.5
    assert r.model.n_states == 18 and np.all(r.model.B[:, 2] == 0) and np.all(r.model.C[2] == 0)
    assert np.all(-r.mimo.poles.real / np.abs(r.mimo.poles) >= 0.05 - 1e-12)


def test_inverse_of_the_spectra_is_biased_by_the_incoherent_output(physical):
    """(6.6) regresses the commands on the measurements: K gamma^2 where the output is partly incoherent; the inverse
    of H1 is not biased by it (what design_from_sysid uses on the physical plant)."""
    keep = physical.keep
    sp = physical.cartesian.select(physical.cartesian.band(0.5, 5.0))
    K_spectra = sysid.inverse_h1(sp.restrict(keep, keep))
    K_h1 = np.linalg.inv(sysid.truncate(sysid.h1(sp), keep))
    gamma2 = sysid.multiple_coherence(sp.restrict(keep, keep))
    ratio = np.abs(K_spectra[:, 0, 0] / K_h1[:, 0, 0])
    # measured: mean ratio 0.9784, mean gamma^2 0.9788
    assert np.mean(ratio) < 0.99 and np.mean(ratio) == pytest.approx(np.mean(gamma2[:, 0]), abs=1e-3)


@pytest.fixture(scope="module")
def physical_designed(physical):
    return design_from_sysid(physical.output, figures=False)


def test_physical_design_from_data_is_5x5(physical_designed):
    d = physical_designed
    assert d.keep == [0, 1, 3, 4, 5] and d.report["condensed"] == ["uz"]
    assert np.all(d.coef[2] == 0) and np.all(d.coef[:, 2] == 0)
    # measured: bias 0.030; finite-difference error 0.081 (20 Hz), 0.056 (17.5 Hz), 0.033 (15 Hz); bandwidth 16.9 Hz
    assert d.report["inverse_estimator"] == "h1" and d.report["inverse_bias_max"] > 0.01
    assert d.report["band_hz"] == [0.1, 15.0] and d.report["ff_fd_error"] < 0.05    # 20 Hz: ~8 %, narrowed
    assert d.report["ff_bands_tried"][0]["fd_error"] > 0.05
    assert d.summary["closed_loop_stable"] and d.summary["ff_tracking_bandwidth_hz"] > 15.0
    assert d.report["closed_loop_spectral_radius_full_model"] < 1
    C = d.lqg.controller.C
    assert np.all(C[2] == 0)                                  # no feedback on the condensed u_z


def test_physical_chapter7_with_the_controller_designed_from_data(physical_designed):
    """Tables 7.2/7.3 on the physical plant with the steel column, El Centro 10 %, the controller designed from data
    alone: NPAE none > 18 %, ff and ff+fb below 6 % (the compensator from the identified models: 4.70 %), NRMSE(ff)
    below half of none (physical statement). Measured: 21.10 / 4.36 / 4.40 %, NRMSE 2.73 / 0.27 %."""
    o = {"plant": {"model": "physical"}, "specimen": {"model": "steel-column"}}
    m = {}
    for mode in ("none", "ff", "ff+fb"):
        r = ident.run_with_controller(physical_designed.output, mode, overrides=o)
        assert not r["aborted"]
        m[mode] = r["summary"]["metrics"]["ux"]
    assert m["none"]["npae_pct"] > 18.0
    assert m["ff"]["npae_pct"] < 6.0 and m["ff+fb"]["npae_pct"] < 6.0
    assert m["none"]["npae_pct"] > 3 * max(m["ff"]["npae_pct"], m["ff+fb"]["npae_pct"])
    assert m["ff"]["nrmse_pct"] < 0.5 * m["none"]["nrmse_pct"]


def test_mimo_fit_bounds_the_poles():
    """A pair is held at the damping bound (a pair outside the band would otherwise drift onto the imaginary axis)
    and the pole magnitudes below ten times the Nyquist frequency (a pole the data do not need would run away)."""
    f = np.linspace(0.5, 20, 40)
    p = np.array([-200.0, -50 + 80j, -50 - 80j])
    H = (1e6 / ((2j * np.pi * f + 200) * ((2j * np.pi * f + 50) ** 2 + 80**2)))[:, None, None]
    start = np.array([-1e6, -3 + 300j, -3 - 300j])                 # zeta = 0.01; |p| beyond the range
    zeta = lambda fit: -fit.poles.real / np.abs(fit.poles)            # noqa: E731
    held = sysid.fit_mimo(f, H, None, start, None, None, DT, max_nfev=1)
    assert np.min(zeta(held)) == pytest.approx(0.05) and np.max(np.abs(held.poles)) == pytest.approx(10 * np.pi / DT)
    free = sysid.fit_mimo(f, H, None, start, None, None, DT, max_nfev=1, min_damping=0.0)
    assert np.min(zeta(free)) == pytest.approx(0.01, rel=1e-3)
    fit = sysid.fit_mimo(f, H, None, start, None, None, DT)
    assert np.min(zeta(fit)) >= 0.05 - 1e-12 and np.max(np.abs(fit.poles)) <= 10 * np.pi / DT * (1 + 1e-12)
    with pytest.raises(ValueError, match="min_damping"):
        sysid.fit_mimo(f, H, None, p, None, None, DT, min_damping=1.0)
