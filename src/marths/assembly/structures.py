"""The numerical substructure of a configuration: reference structure, its partition, the integrator (thesis 2.1, 7.3).

``[structure] model`` chooses the reference structure:

* ``sdof``: the Chapter 7 SDOF, k0 = k_num + k_exp (7.12)-(7.13);
* ``shear-building``: ``stories`` floors of mass ``story_mass``, stories of stiffness ``story_stiffness`` (story 1
  includes the specimen's k_exp), a linear, bilinear or Bouc-Wen law per story, Rayleigh damping ``zeta`` on modes 1-2;
* ``matrices``: M, K (and C, else Rayleigh ``zeta``) from ``matrices`` (NPZ or a folder of CSV files) or given in the
  file as ``mass_matrix``, ``stiffness_matrix`` (``damping_matrix``);
* ``opensees``: the shear building above, built and stepped in OpenSees (openseespy).

In a hybrid test the model's interface DOFs (``interface_dofs``, default the first) drive the setup DOFs named in
``interface`` (default the setup's first DOFs); the numerical part is the reference minus the experimental part at
those DOFs (``k_exp`` for one interface DOF, or the matrices ``k_exp_matrix``, ``c_exp_matrix``, ``m_exp_matrix``),
with the ground forcing of the reference mass, and the measured force takes the specimen's place.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import ConfigError
from ..substructure import SDOFParameters
from ..substructure.hybrid import NumericalSubstructure, ground_signals
from ..substructure.laws import Bilinear, BoucWen
from ..substructure.models import StructuralModel, from_matrices, partition, sdof_chapter7, shear_building


def sdof_parameters(cfg: dict) -> SDOFParameters:
    st = cfg["structure"]
    return SDOFParameters(st["f_n_hz"], st["zeta"], st["k_exp"], st["k_num"], st["m"], st["c"])


def _law(st: dict):
    n = st["stories"]
    if st["law"] == "linear":
        return None
    cls = Bilinear if st["law"] == "bilinear" else BoucWen
    return cls(np.full(n, st["story_stiffness"]), np.full(n, st["yield_force_kN"]), st["post_yield_ratio"])


def _inline_matrices(st: dict) -> StructuralModel:
    from ..substructure.models import rayleigh_damping

    M = np.asarray(st["mass_matrix"], float)
    K = np.asarray(st["stiffness_matrix"], float)
    if M.ndim == 2 and M.shape[0] == 1 and M.shape[1] > 1 and K.shape[0] == M.shape[1]:
        M = np.diag(M[0])  # one row of lumped masses
    C = (np.asarray(st["damping_matrix"], float) if st["damping_matrix"] is not None
         else rayleigh_damping(M, K, st["zeta"]))
    iota = None if st["iota"] is None else np.asarray(st["iota"], float)
    return StructuralModel(M, K, C, iota=iota, name="matrices from the configuration")


def reference_model(cfg: dict):
    """The whole reference structure of the configuration (what ``marths simulate`` integrates), with
    ``structure.iota`` when it is given."""
    model = _reference_model(cfg)
    iota = cfg["structure"]["iota"]
    if iota is not None and cfg["structure"]["model"] != "matrices":
        try:
            model = model.replace(iota=np.asarray(iota, float))
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"structure.iota: {exc}") from None
    return model


def _sdof_reference(cfg: dict):
    return sdof_chapter7(sdof_parameters(cfg), reference=True)


def _shear_building_reference(cfg: dict):
    st = cfg["structure"]
    return shear_building(st["stories"], st["story_mass"], st["story_stiffness"], st["zeta"], law=_law(st))


def _matrices_reference(cfg: dict):
    st = cfg["structure"]
    if st["matrices"]:
        iota = None if st["iota"] is None else np.asarray(st["iota"], float)
        return from_matrices(st["matrices"], zeta=st["zeta"], iota=iota)
    if st["mass_matrix"] is not None and st["stiffness_matrix"] is not None:
        return _inline_matrices(st)
    raise ConfigError("structure.model = 'matrices' needs structure.matrices (an NPZ file or a CSV folder) or "
                      "structure.mass_matrix and structure.stiffness_matrix")


#: the reference structure of each built-in substructure (``marths simulate`` integrates it whole)
REFERENCE_MODELS = {"sdof": _sdof_reference, "shear-building": _shear_building_reference,
                    "matrices": _matrices_reference, "opensees": _shear_building_reference}


def _reference_model(cfg: dict):
    model = cfg["structure"]["model"]
    if model not in REFERENCE_MODELS:
        raise ConfigError(f"structure.model = '{model}' has no reference model here")
    return REFERENCE_MODELS[model](cfg)


def integrator_params(cfg: dict) -> dict:
    """Scheme parameters from the configuration (only those that are set)."""
    st = cfg["structure"]
    p = {k: st[k] for k in ("rho_inf", "alpha", "iterations") if st[k] is not None}
    if st["force_predictor"]:
        p["k_exp"] = experimental_matrices(cfg, len(interface_dofs(cfg)))[0]
    return p


def interface_dofs(cfg: dict) -> list[int]:
    st = cfg["structure"]
    return [0] if st["interface_dofs"] is None else list(st["interface_dofs"])


def experimental_matrices(cfg: dict, n_if: int):
    """(K^E, C^E, M^E) at the interface DOFs: ``k_exp`` for one interface DOF, or the ``*_exp_matrix`` keys."""
    st = cfg["structure"]

    def mat(key, scalar):
        if st[key] is not None:
            A = np.asarray(st[key], float)
            if A.shape != (n_if, n_if):
                raise ConfigError(f"structure.{key} is {A.shape[0]}x{A.shape[1]}, the model has {n_if} interface "
                                  f"DOFs")
            return A
        return scalar * np.eye(n_if)

    return mat("k_exp_matrix", st["k_exp"]), mat("c_exp_matrix", 0.0), mat("m_exp_matrix", 0.0)


def numerical_part(cfg: dict):
    """The partition of the reference at the interface DOFs (the model the hybrid loop integrates)."""
    st = cfg["structure"]
    if st["model"] == "sdof":
        model = sdof_chapter7(sdof_parameters(cfg), reference=False)
        return model if st["iota"] is None else model.replace(iota=np.asarray(st["iota"], float))
    idx = interface_dofs(cfg)
    KE, CE, ME = experimental_matrices(cfg, len(idx))
    return partition(reference_model(cfg), KE, interface_dofs=idx, c_exp=CE, m_exp=ME).numerical


def hybrid_substructure(cfg: dict, dt: float, setup, ground=None):
    """The numerical substructure of a hybrid test, driving the setup's DOFs named in ``structure.interface``; with
    ``structure.rate_divisor`` r > 1 the model steps at r dt in a worker, behind a multi-rate wrapper (thesis 2.2);
    with ``structure.force_correction`` / ``force_estimator`` its force input is compensated (thesis 2.5)."""
    from ..substructure.force_compensation import from_config

    return from_config(cfg, _hybrid_substructure(cfg, dt, setup, ground), setup, dt,
                       lambda n_if: experimental_matrices(cfg, n_if)[0])


def _hybrid_substructure(cfg: dict, dt: float, setup, ground=None):
    st = cfg["structure"]
    r = st["rate_divisor"]
    if r > 1:
        from ..substructure.multirate import MultiRateSubstructure

        inner = _single_rate(cfg, r * dt, setup, ground)
        return MultiRateSubstructure(inner, r, extrapolation=st["extrapolation"],
                                     threaded=st["model_worker"] != "inline",
                                     worker="process" if st["model_worker"] == "process" else "thread", dt=dt)
    return _single_rate(cfg, dt, setup, ground)


def _single_rate(cfg: dict, dt: float, setup, ground=None):
    st = cfg["structure"]
    interface = st["interface"]
    if ground is None:
        ground = ground_signals(1, cfg["record"]["units"])
    if st["model"] == "opensees":
        return _opensees(cfg, dt, setup)
    model = numerical_part(cfg)
    try:
        return NumericalSubstructure(model, st["integrator"], dt, dofs=setup.dofs, forces=setup.forces,
                                     interface=interface, ground=ground, **integrator_params(cfg))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"structure.integrator = '{st['integrator']}': {exc}") from None


def _opensees(cfg: dict, dt: float, setup):
    from ..substructure.opensees import OpenSeesShearBuilding

    interface = cfg["structure"]["interface"]
    if cfg["record"].get("source", "auto") != "auto":     # it prepares [record] name itself, at its own step
        raise ConfigError(f"structure.model = 'opensees' reads record.name itself: record.source = "
                          f"'{cfg['record']['source']}' is not supported (use 'auto')")
    return OpenSeesShearBuilding.from_config(cfg, dt, hybrid=True, dofs=setup.dofs, forces=setup.forces,
                                             interface=interface[0] if interface else 0)


def substructure_factory(options, ctx):
    """The registry's factory of every built-in ``[structure] model``: the numerical substructure of the hybrid
    test (reference model, partition, integrator, multi-rate and force compensation as ``[structure]`` asks)."""
    return hybrid_substructure(ctx.config, ctx.dt, ctx.setup, ctx.ground)


#: name -> (factory, option keys, one-line description), registered by marths.assembly.builtins
SUBSTRUCTURES: dict[str, tuple[Callable, dict, str]] = {
    "sdof": (substructure_factory, {}, "the Chapter 7 SDOF (7.5)-(7.21)"),
    "shear-building": (substructure_factory, {}, "n-story shear building, linear, bilinear or Bouc-Wen stories"),
    "matrices": (substructure_factory, {}, "M, K (C) from a file or from the configuration"),
    "opensees": (substructure_factory, {}, "the shear building built and stepped in OpenSees (openseespy)"),
}
