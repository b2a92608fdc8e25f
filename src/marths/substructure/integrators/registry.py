"""The table of built-in integrators, their descriptions and :func:`make_integrator` (built-in and plug-in)."""

from __future__ import annotations

from ...errors import ConfigError
from ..structural_model import StructuralModel
from .base import Integrator
from .explicit import CR, CentralDifference, KRAlpha, NewmarkChang, NewmarkExplicit
from .implicit import HHT, Newmark
from .splitting import OS, AlphaOS
from .state_space import RK4, Rosenbrock2, Rosenbrock3

__all__ = ["INTEGRATORS", "UNCONDITIONALLY_STABLE", "describe", "make_integrator"]


INTEGRATORS: dict[str, type[Integrator]] = {
    cls.name: cls for cls in (CentralDifference, Newmark, NewmarkExplicit, HHT, NewmarkChang, OS, AlphaOS, CR,
                              KRAlpha, RK4, Rosenbrock2, Rosenbrock3)
}

#: the schemes that are unconditionally stable for linear systems
UNCONDITIONALLY_STABLE = tuple(k for k, c in INTEGRATORS.items() if c.unconditionally_stable)


_ALIASES = {"kr": "kr-alpha", "kralpha": "kr-alpha", "alphaos": "alpha-os", "hht-alpha": "hht",
            "average-acceleration": "newmark", "central-difference": "cdm"}


def _key(name) -> str:
    key = str(name).strip().lower().replace("_", "-")
    return _ALIASES.get(key, key)


def _registered() -> tuple[str, ...]:
    """Names of the integrators registered in :mod:`marths.registry` (imported lazily: no import cycle)."""
    from ... import registry

    return registry.names("integrator")


def _plugin(name):
    """(registered name, registry entry) of a plug-in integrator, or None."""
    from ... import registry

    names = registry.names("integrator")
    for cand in dict.fromkeys((str(name), str(name).strip(), _key(name))):
        if cand in names:
            return cand, registry.get("integrator", cand)
    return None


def _unknown(name) -> ConfigError:
    known = list(INTEGRATORS) + [k for k in _registered() if k not in INTEGRATORS]
    return ConfigError(f"unknown integrator {name!r} (known: {', '.join(known)})")


def describe(name: str | None = None):
    """The one-line description of ``name`` (built-in or registered), or {name: description} of the built-ins."""
    if name is None:
        return {k: c.describe for k, c in INTEGRATORS.items()}
    key = _key(name)
    if key in INTEGRATORS:
        return INTEGRATORS[key].describe
    found = _plugin(name)
    if found is None:
        raise _unknown(name)
    entry = found[1]
    text = getattr(entry.factory, "describe", None)
    return text if isinstance(text, str) and text else entry.doc


def _lookup(name: str) -> type[Integrator]:
    """The built-in class of ``name`` (aliases resolved); ConfigError naming the known (built-in and registered)."""
    key = _key(name)
    if key not in INTEGRATORS:
        raise _unknown(name)
    return INTEGRATORS[key]


def make_integrator(name: str, model: StructuralModel, dt: float, **params) -> Integrator:
    """An integrator ``name`` for ``model`` at step ``dt`` (s) with scheme ``params``.

    Built-in names (:data:`INTEGRATORS`, with their aliases) first; any other name is looked up among the plug-ins of
    :mod:`marths.registry` (``register_integrator(name, factory)``) and built as ``factory(model, dt, **params)``.
    """
    cls = INTEGRATORS.get(_key(name))
    if cls is not None:
        factory, label = cls, cls.name
    else:
        found = _plugin(name)
        if found is None:
            raise _unknown(name)
        label, entry = found
        factory = entry.factory
    try:
        return factory(model, dt, **params)
    except TypeError as exc:
        msg = str(exc)
        if "unexpected keyword" in msg:
            bad = msg.split("'")[1] if "'" in msg else msg
            if isinstance(factory, type) and issubclass(factory, Integrator):
                allowed = sorted(set(factory.params) | {"k_exp", "storage"} |
                                 ({"rho_inf"} if factory in (HHT, AlphaOS) else set()))
                listed = f" (parameters: {', '.join(allowed)})"
            else:
                listed = ""
            raise ConfigError(f"integrator {label!r} has no parameter {bad!r}{listed}") from None
        raise
