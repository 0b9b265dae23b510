"""flexarm: modelling, simulation and control of planar flexible-link robot arms.

The layers, from the bottom up:

* :mod:`flexarm.params` and :mod:`flexarm.presets`: the physical parameters
  (frozen dataclasses, TOML files, the Quanser 2DSFL preset);
* :mod:`flexarm.modes`: clamped-mass eigenfunctions of each link;
* :mod:`flexarm.model`: the assumed-mode Lagrangian model, its outputs,
  reduced hub dynamics, linearisation and modal analysis
  (compiled kernels in :mod:`flexarm._kernels`);
* :mod:`flexarm.hardware`, :mod:`flexarm.signals`: drives, sensors,
  references and disturbances; :mod:`flexarm.measurement`: the layout of
  the measurement vector (channel names and indices);
* :mod:`flexarm.control`: the controller interface, open loop and LQR;
* :mod:`flexarm.simulate`: the sampled-data closed-loop simulator (the
  loop chosen in :mod:`flexarm._loops`, compiled in
  :mod:`flexarm._simkernel`; results in :mod:`flexarm.results`), which
  imports no observer;
* :mod:`flexarm.observers`: disturbance observers on the
  :class:`~flexarm.observers.base.Observer` contract, and the composite
  controller that reaches the compiled loop through ``compiled_loop()``;
* :mod:`flexarm.cli`: the ``flexarm`` command.
"""

from importlib.metadata import PackageNotFoundError, version

from . import _numba_cache  # noqa: F401  (first: numba's cache location, before any kernel is decorated)
from .errors import ConfigError, PerformanceWarning, SimulationError
from .measurement import MeasurementLayout
from .model import OUTPUTS, ArmModel, ModalAnalysis
from .modes import LinkModes, frequency_roots, link_modes
from .params import Arm, Hub, Link, Payload, arm_from_dict, load_arm
from .presets import PRESETS, preset, preset_comments, preset_hardware
from .results import SimulationResult
from .simulate import DivergenceError, simulate, simulate_batch

try:
    __version__ = version("flexarm")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0+unknown"

__all__ = [
    "OUTPUTS",
    "PRESETS",
    "Arm",
    "ArmModel",
    "ConfigError",
    "DivergenceError",
    "SimulationResult",
    "Hub",
    "Link",
    "LinkModes",
    "MeasurementLayout",
    "ModalAnalysis",
    "Payload",
    "PerformanceWarning",
    "SimulationError",
    "__version__",
    "arm_from_dict",
    "frequency_roots",
    "link_modes",
    "load_arm",
    "preset",
    "preset_comments",
    "preset_hardware",
    "simulate",
    "simulate_batch",
]
