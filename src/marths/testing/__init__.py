"""Check a block against the contracts of :mod:`marths.blocks`: what the conformance test does to every registered
block, for a plug-in author's own (docs/blocks.md, "Checking your block")::

    from marths.testing import check_block

    report = check_block("compensator", "lead")              # a registered name, in the Chapter 7 test
    report = check_block("compensator", my_factory, options={"kp": 0.5}, config="test.toml")
    report = check_block("plant", MyPlant(...), setup=my_setup, config=cfg)   # an object, other blocks given
    print(report)                                            # one line per check

:func:`check_block` builds the block into a test (the configuration's, default the Chapter 7 test; its other
blocks from the configuration or given), then checks, in order: its **contract** (the run-time members of its
role), its **declarations** (Signals with a unit per channel, the setup's channels in the same role, names and
units, and :func:`marths.blocks.check_assembly`), its steps **in place** on preallocated arrays (not rebinding
them, not writing its inputs), that **reset** undoes a step, a **non-finite input** (a setup's ``measure``
returns False, a compensator or substructure does not raise and recovers on ``reset``, a plant never turns a NaN
command into a trusted reading), its optional **capabilities**, ``lti()`` where it is **Linear**, and a **run** of
``duration`` s (1) through ``marths.run`` (nothing written). An integrator is checked in its smallest loop: the
Chapter 7 reference SDOF for one second under a step of ground acceleration, against the closed form. A record
source is checked on the ground motion it gives the test, a DAQ model as a plant around the configuration's plant
(:mod:`marths.testing.sources`).

It returns a :class:`CheckReport` (``report.ok``, ``report.failures``, ``report.check("run")``) or raises
:class:`BlockCheckError` (an AssertionError) whose message lists every failed check, one a line.
"""

from .check import check_block
from .checks import CAPABILITIES, capabilities
from .integrators import closed_form, reference_sdof
from .results import BlockCheckError, Check, CheckFailure, CheckReport

__all__ = ["check_block", "CheckReport", "Check", "BlockCheckError", "CheckFailure", "capabilities",
           "CAPABILITIES", "reference_sdof", "closed_form"]
