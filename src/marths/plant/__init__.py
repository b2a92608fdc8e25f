"""The experimental side: the Plant contract, the virtual LBCB (identified and physical), the LTI plant, the DAQ model."""

from .actuators import ActuatorModel, load_actuator_models
from .base import Plant
from .column import ColumnParams, SteelColumn
from .daq import DAQParams
from .daqmodel import Channels, DAQPlant
from .hydraulics import HydraulicParams
from .lti import LTIModel, LTIPlant, Specimen
from .model_files import load_model
from .physical import PhysicalLBCB, PhysicalParams, build_physical_plant
from .specimen import rod_cartesian_stiffness
from .virtual import NoiseLevels, SensorGainPlant, VirtualLBCB

__all__ = ["ColumnParams", "SteelColumn", "DAQParams", "HydraulicParams", "PhysicalLBCB", "PhysicalParams",
           "build_physical_plant", "ActuatorModel", "load_actuator_models", "Plant", "rod_cartesian_stiffness",
           "NoiseLevels", "SensorGainPlant", "VirtualLBCB", "LTIModel", "LTIPlant", "Specimen", "DAQPlant",
           "Channels", "load_model"]
