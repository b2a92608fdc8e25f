"""The ``marths`` command: parses, calls the library, prints. One convention for every command (docs/cli.md).

* ``--output DIR`` is always a folder and ``--name STEM`` the file stem; an ``--output`` that ends in the file's
  suffix (``.h5``, ``.json``) keeps meaning that file. An existing file is never overwritten: the next free numbered
  name is taken (``<stem>_2``) unless ``--overwrite`` is given. ``--no-figures`` and ``-q`` on every command.
* ``--json`` prints one object on stdout: ``command``, ``version``, ``output`` (the main file written, or null),
  ``files`` (every file written, figures included), ``config`` (what was tested), ``timing``, the command's own
  results, and ``pass`` where the command checks something. Progress and messages go to stderr.
* Exit status: 0 done; 1 bad input, or a check that failed; 2 a run aborted by an interlock or by the operator.
  Usage errors are one line with a pointer to ``--help``; a closed pipe ends quietly.

The package, by command family: :mod:`.common` (the conventions above: progress, messages, the JSON object, the
flags that override a configuration), :mod:`.hybrid` (run, compare, simulate), :mod:`.servers` (target, site,
console), :mod:`.design` (identify, design, calibrate, kinematics, plant-check), :mod:`.records` (inspect, plot,
report, capacity, config), :mod:`.batch` (benchmark, campaign), :mod:`.parser` (the parser composed of one builder
per command, and :func:`main`). The thesis's reference values it prints are in :mod:`marths.metrics.thesis`.
"""

from __future__ import annotations

from ..metrics.thesis import CALIBRATION_LIMITS, THESIS_TABLE_7_2, THESIS_TABLE_7_3
from .batch import cmd_benchmark, cmd_campaign
from .common import PRESETS, STRATEGY
from .design import cmd_calibrate, cmd_design, cmd_identify, cmd_kinematics, cmd_plant_check
from .hybrid import cmd_compare, cmd_run, cmd_simulate
from .parser import build_parser, main
from .records import cmd_capacity, cmd_config, cmd_inspect, cmd_plot, cmd_report
from .servers import cmd_console, cmd_site, cmd_target

__all__ = ["main", "build_parser", "THESIS_TABLE_7_2", "THESIS_TABLE_7_3", "CALIBRATION_LIMITS", "STRATEGY",
           "PRESETS", "cmd_run", "cmd_compare", "cmd_simulate", "cmd_target", "cmd_site", "cmd_console",
           "cmd_identify", "cmd_design", "cmd_calibrate", "cmd_kinematics", "cmd_plant_check", "cmd_capacity",
           "cmd_inspect", "cmd_plot", "cmd_report", "cmd_config", "cmd_benchmark", "cmd_campaign"]
