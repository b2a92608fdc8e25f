"""Hardware drivers: plants that talk to a real data-acquisition unit (docs/hardware.md).

* :mod:`.visa_daq` -- ``[plant] model = "visa-daq"``: a Keysight 34970A/34972A/DAQ970A/DAQ973A-family SCPI
  data-acquisition/switch unit over VISA (pyvisa), tested against the simulated DAQ970A of ``daq970a.yaml``
  (pyvisa-sim). Not real-time: a pseudo-dynamic (slow) test.

Nothing here is imported by the loop or by ``import marths``; pyvisa is imported when a driver is built.
"""

from .visa_daq import (SIMULATED_DEVICE, SIMULATED_RESOURCE, VISA_DAQ_KEYS, CalibrationMap, ChannelCal, VisaDAQPlant,
                       load_calibration, visa_daq_factory)

__all__ = ["SIMULATED_DEVICE", "SIMULATED_RESOURCE", "VISA_DAQ_KEYS", "CalibrationMap", "ChannelCal", "VisaDAQPlant",
           "load_calibration", "visa_daq_factory"]
