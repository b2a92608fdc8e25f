"""The model a model-based design works on: the python-control model of a plant in actuator space."""

from __future__ import annotations

from ..blocks import DesignModeled, Linear, Wrapping
from ..errors import ConfigError


def design_model(plant):
    """The python-control model of the plant in actuator space that a design uses (q -> strokes).

    A plant offers ``design_model()`` (:class:`~marths.blocks.DesignModeled`: the physical LBCB's identified transfer
    functions it was fitted to) or its own ``lti()`` (:class:`~marths.blocks.Linear`: q -> strokes, possibly followed
    by forces: the first outputs, one per actuator, are used); a wrapper with neither is looked through to its inner
    plant; a plant with neither cannot be designed on from its model.
    """
    if isinstance(plant, DesignModeled):
        return plant.design_model()
    if isinstance(plant, Linear):
        sys = plant.lti()
        n = len(plant.actuators)
        return sys[:n, :n] if sys.noutputs > n else sys
    if isinstance(plant, Wrapping) and plant.inner is not None:
        return design_model(plant.inner)
    raise ConfigError(f"the plant ({type(plant).__name__}) offers no model to design on (lti() or design_model()); "
                      "use compensation.mode = 'none', 'lti' or a controller file")
