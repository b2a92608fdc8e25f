"""A plant around another plant: what every wrapper (DAQ converters, injected faults, ...) forwards to the one inside.

A wrapper owns its readings (``lvdt``, ``sensors``, ``load_cells``) and its ``reset``/``step``; the rest comes from the
plant inside (``.inner``), looked up through the whole chain of wrappers: its monitors, its LTI description and design
model (without what the wrapper adds), its forward-kinematics failure count, and any other attribute for reading
(``pose``, ``force``, ``supply_pressure``, ``platform``, ...).
"""

from __future__ import annotations


class PlantWrapper:
    """Base of the plants that wrap another plant (``self.inner``); see the module docstring."""

    inner = None

    def monitors(self) -> dict:
        """The inner plant's extra channels."""
        fn = getattr(self.inner, "monitors", None)
        return dict(fn()) if callable(fn) else {}

    def lti(self):
        """The inner plant's LTI description (without what this wrapper adds)."""
        return self.inner.lti()

    def design_model(self):
        """The inner plant's design model (its ``design_model()``, else its ``lti()``), without this wrapper."""
        fn = getattr(self.inner, "design_model", None)
        return fn() if callable(fn) else self.inner.lti()

    @property
    def fk_failures(self) -> int:
        """The inner plant's count of forward-kinematics failures (virtual LBCB), else 0."""
        return getattr(self.inner, "fk_failures", 0)

    def __getattr__(self, name):
        # the inner plants' other attributes, for reading, through the chain of wrappers (.inner)
        if name.startswith("_") or name == "inner":
            raise AttributeError(name)
        plant = self.__dict__.get("inner")
        for _ in range(16):
            if plant is None:
                break
            try:
                return getattr(plant, name)
            except AttributeError:
                plant = getattr(plant, "inner", None)
        raise AttributeError(f"'{type(self).__name__}' object (and the plants inside it) has no attribute '{name}'")
