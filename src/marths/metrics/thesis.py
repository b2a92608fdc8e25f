"""Reference values printed in the thesis, with their table and figure numbers: what ``marths run``, ``marths
compare``, ``marths calibrate`` and the report of a run (:mod:`marths.report.runreport`) print beside their own
results when the scenario is the thesis's."""

from __future__ import annotations

__all__ = ["THESIS_TABLE_7_2", "THESIS_TABLE_7_3", "CALIBRATION_LIMITS"]

#: thesis Table 7.3: El Centro at 10 % of PGA, u_x tracking, {compensation mode: (NPAE %, NRMSE %)}
THESIS_TABLE_7_3 = {"none": (27.18, 1.94), "ff": (5.28, 0.41), "ff+fb": (5.31, 0.41)}  # El Centro 10 %, Table 7.3
#: thesis Table 7.2: El Centro at 3 % of PGA, u_x tracking, {compensation mode: (NPAE %, NRMSE %)}
THESIS_TABLE_7_2 = {"none": (27.13, 2.49), "ff": (5.25, 1.00), "ff+fb": (5.23, 1.01)}  # El Centro 3 %, Table 7.2

#: thesis Figures 4.6-4.7: the largest errors after calibration (translation mm, rotation deg)
CALIBRATION_LIMITS = {"command_error": (0.25, 0.05), "measurement_error": (0.2, 0.03)}
