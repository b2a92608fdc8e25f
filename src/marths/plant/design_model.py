"""The model a model-based design works on: the python-control model of a plant in actuator space."""

from __future__ import annotations

from ..errors import ConfigError


def design_model(plant):
    """The python-control model of the plant in actuator space that a design uses (q -> strokes).

    A plant offers ``design_model()`` (the physical LBCB: the identified transfer functions it was fitted to) or
    its own ``lti()`` (q -> strokes, possibly followed by forces: the first outputs, one per actuator, are used); a
    plant with neither cannot be designed on from its model.
    """
    fn = getattr(plant, "design_model", None)
    if callable(fn):
        return fn()
    fn = getattr(plant, "lti", None)
    if callable(fn):
        sys = fn()
        n = len(plant.actuators)
        return sys[:n, :n] if sys.noutputs > n else sys
    inner = getattr(plant, "inner", None)
    if inner is not None:
        return design_model(inner)
    raise ConfigError(f"the plant ({type(plant).__name__}) offers no model to design on (lti() or design_model()); "
                      "use compensation.mode = 'none', 'lti' or a controller file")
