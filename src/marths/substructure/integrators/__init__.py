"""Step-wise integrators of the numerical substructure (thesis Section 2.3, eqs. 2.13-2.75).

Every scheme advances M u'' + C u' + r(u) = p - L f_if (2.10) one step of dt per call::

    integ = make_integrator("kr-alpha", model, dt=1e-3, rho_inf=0.5)
    integ.reset()
    for k in range(n):
        send(integ.u)                     # the displacement the scheme commands for t_k
        f_if = measure()                  # interface force measured at that displacement
        integ.step(p[k], f_if)            # -> integ.u is the displacement to send for t_{k+1}

or, under a ground motion, ``integ.step_ground(ag[k], f_if, ag[k + 1])`` (p = -M_g iota ag built without
allocation; ``ag`` is a float for one ground component or an (n_g,) array for ``iota`` of shape (n, n_g)).

Modules: :mod:`.linalg` (band kernels, operators, storage choice), :mod:`.base` (:class:`Integrator`, the restoring
force), :mod:`.explicit` (cdm, newmark-explicit, chang, cr, kr-alpha), :mod:`.implicit` (hht, newmark),
:mod:`.splitting` (os, alpha-os), :mod:`.state_space` (rk4, rosenbrock2, rosenbrock3 and the RK4 helpers),
:mod:`.registry` (the table, :func:`make_integrator`, plug-ins), :mod:`.analysis` (amplification matrix, spectral
properties).

Ordering in the hybrid loop
---------------------------
Call k receives the external load p_k = p(t_k) and the interface force f_k measured at the displacement sent for
t_k. What happens in the call depends on the scheme:

* explicit in the displacement (cdm, newmark-explicit, chang, cr, kr-alpha): equilibrium at t_k is completed with
  the measured f_k (and the law evaluated at u_k), then u_{k+1} follows from quantities at t_k only -- no
  prediction is needed, this is exactly how these schemes run a hybrid test;
* operator splitting (os, alpha-os): the sent displacement is the predictor u~_k; the corrector at t_k uses f_k
  measured there (2.50) and the next predictor u~_{k+1} is sent;
* implicit (newmark, hht) and the state-space schemes (rk4, rosenbrock2, rosenbrock3) need the interface force
  over or at the end of the step, before it can be measured. They use the predictor
  f(u) = f_k + K_E (u_if - u_if,k), with K_E = ``k_exp`` the (estimated) experimental stiffness (default 0: the
  force is held over the step, as the Chapter 7 RK4 does).

The load at the end of the step (``ag_next`` / ``p_next``)
----------------------------------------------------------
The ground acceleration is a record, so the load at t_{k+1} is known in advance; ``step_ground(ag, f, ag_next)``
(and ``step(p, f, p_next)``) pass it to the schemes that need the load inside or at the end of the step
(``Integrator.next_load``):

* newmark, hht: the equilibrium at t_{k+1} (2.37) uses p_{k+1} = p(ag_next) -- the textbook schemes;
* rk4: the load is interpolated linearly, p(t_k + c dt) = (1 - c) p_k + c p_{k+1}, at the stage times
  c = 0, 1/2, 1/2, 1; the dense linear form is the exact one-matrix update x+ = Phi x + G0 p_k + G1 p_{k+1}
  (:func:`rk4_lti_propagators_interpolated`);
* rosenbrock2, rosenbrock3: the load is interpolated at the stage times t_k + alpha_i dt and its time derivative
  (p_{k+1} - p_k)/dt enters the stages as the non-autonomous Rosenbrock term gamma_i dt^2 f_t, so rosenbrock3 keeps
  its third order on a linear model under the interpolated load;
* cdm, newmark-explicit, chang, cr, kr-alpha, os, alpha-os use the load at t_k only (the os/alpha-os corrector is
  the equilibrium at t_k, with p_k): ``ag_next`` is ignored.

Without ``ag_next`` the load is held, p_{k+1} = p_k, the zero-order hold of the loop's sampling: this delays the
implicit and state-space schemes' response by one step (half a step for rk4/rosenbrock) against the load, which is
a first-order error in dt (O((omega dt)^2) on the peaks). The measured interface force is held (or predicted with
K_E) in every case: it is only measured at t_k.

After ``step``: ``u`` holds the displacement to send next (always), ``v`` and ``a`` the scheme's velocity and
acceleration; where a scheme completes v, a at t_{k+1} only once f_{k+1} is known (cdm, newmark-explicit, chang,
cr, kr-alpha) they are those of t_k, for os/alpha-os ``v`` is the velocity predictor (see each class).

``k_exp`` also enters the constant matrices of the model-based schemes (chang, os, alpha-os, cr, kr-alpha, rk4 and
rosenbrock Jacobians): their unconditional stability in a hybrid test rests on the total initial stiffness
K0 + L K_E L^T. ``p`` is any load vector; :meth:`Integrator.step_ground` builds p = -M_g iota ug'' itself, with
M_g the model's ``ground_mass`` (M itself by default; the reference mass for a partitioned numerical part).

Nonlinear models: the explicit schemes (and os/alpha-os at the predictor, rk4 and the Rosenbrock stages) evaluate
the restoring law directly; newmark and hht iterate Newton with the law's tangent for ``iterations`` corrections
(fixed, for real time; ``tol`` > 0 stops earlier); the Rosenbrock schemes keep the Jacobian of the initial
stiffness frozen (2.75, as LSRT2/LSRT3).

Plug-ins: a name that is not built in is looked up in :mod:`marths.registry` (``register_integrator(name, cls)``)
and called as ``factory(model, dt, **params)``.

Linear algebra and speed
------------------------
Every constant matrix (effective matrices, their inverses or factors, the CR/KR weighting matrices) is built at
construction. ``storage="auto"`` picks, from the bandwidth of M, C and K0:

* ``"banded"`` (n >= 24 and bandwidth small): matrices are kept in band storage and applied by numba kernels;
  inverses are never formed -- a product like alpha1 = alpha^-1 M is applied as a banded multiply followed by a
  banded LU solve (factorized once, no pivoting: the effective matrices are symmetric positive definite). A shear
  building is tridiagonal, so a step costs O(n): this is how >= 1000 DOFs fit in 1 ms;
* ``"dense"``: chains are multiplied out into one dense matrix at construction (BLAS matvec per step, ~n^2);
  right for small or full (modal damping, file) models.
Diagonal matrices (lumped masses) are applied elementwise in both. Nonlinear implicit iterations re-assemble the
tangent in band storage (chain/DOF laws) and factorize it in O(n), or solve densely. The step paths allocate
nothing: every work array is allocated at construction.
"""

from .analysis import amplification_matrix, spectral_properties
from .base import Integrator
from .explicit import CR, CentralDifference, KRAlpha, NewmarkChang, NewmarkExplicit
from .implicit import HHT, Newmark
from .registry import INTEGRATORS, UNCONDITIONALLY_STABLE, describe, make_integrator
from .splitting import OS, AlphaOS
from .state_space import (RK4, Rosenbrock2, Rosenbrock3, rk4_lti_propagators, rk4_lti_propagators_interpolated,
                          rk4_step)

__all__ = ["Integrator", "INTEGRATORS", "make_integrator", "describe", "amplification_matrix",
           "spectral_properties", "UNCONDITIONALLY_STABLE", "rk4_step", "rk4_lti_propagators",
           "rk4_lti_propagators_interpolated", "CentralDifference", "NewmarkExplicit", "NewmarkChang", "CR",
           "KRAlpha", "HHT", "Newmark", "AlphaOS", "OS", "RK4", "Rosenbrock2", "Rosenbrock3"]
