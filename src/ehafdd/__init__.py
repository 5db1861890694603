"""ehafdd: fault detection and diagnosis of electro-hydrostatic actuators.

Reproduces and extends the thesis "Electro-hydrostatic Actuator Fault Detection and
Diagnosis": the EHA filter model (eq. 6-4), a high-fidelity rig simulator, IMM-EKF and
IMM-SVSF (fixed and varying boundary layer) fault diagnosis over nine conditions.

Sub-modules: :mod:`ehafdd.params`, :mod:`ehafdd.model`, :mod:`ehafdd.signals`, ...
Importing the package changes no global state.
"""

from ._version import __version__
from .errors import EhafddError, EhafddWarning
from .params import EHAParams, default_params, load_params

__all__ = ["__version__", "EhafddError", "EhafddWarning", "EHAParams", "default_params", "load_params"]
