r"""The registry of FDD strategies: one record per strategy, looked up by name.

A *strategy* is a bank of mode-matched filters (one per condition of the parameter
file) combined by the IMM of :mod:`ehafdd.imm`.  Everything that differs between
strategies lives in its :class:`Strategy` record:

* ``name`` (the CLI and file spelling, e.g. ``imm-svsf-vbl``) and ``label`` (for tables);
* ``measurement``: the :class:`~ehafdd.measurements.MeasurementModel` it filters
  (z, H and the key of its R in the parameter file);
* ``build_reference``: builds one NumPy reference mode filter (:mod:`ehafdd.filters`);
* ``fast_kernel`` / ``fast_arguments``: the numba kernel of the whole bank in
  :mod:`ehafdd.filters._fast` and its strategy-specific arguments;
* ``nis_dof``: degrees of freedom of a consistent filter's NIS (= m);
* ``settings`` (fixed choices, e.g. the boundary layer) and ``defaults`` (the tunable
  options it reads, with their default values, e.g. the VBL saturation rule);
* ``in_thesis``: whether ``reproduce`` runs it by default (the thesis tables exist only
  for the three strategies of Chapter 3).

Consumers loop over :func:`all_strategies` / :func:`strategy_names` or call
:func:`get_strategy`; nothing else compares strategy names.  Adding a mode filter (for
example an unscented Kalman filter) means: its filter module and tests, a numba kernel
of the bank, and one :class:`Strategy` entry in :data:`_REGISTRY` below.

The conditions (modes) are not part of a strategy: they are read from the parameter
file (:attr:`ehafdd.params.EHAParams.conditions`), so a tenth condition is a change of
that file only.

References
----------
Thesis Chapter 3 (IMM-EKF, IMM-SVSF with fixed and varying boundary layer),
eqs. (6-6) and (6-7) (measurement models), Section 6 (settings).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .filters import SVSF, EHAModeModel, ExtendedKalmanFilter
from .filters.sif import SlidingInnovationFilter
from .filters.svsf import PSI_SHAPE, SATURATION
from .filters.ukf import UnscentedKalmanFilter, sigma_weights
from .measurements import MeasurementModel, measurement_model
from .params import FilterSettings

__all__ = [
    "Strategy",
    "OPTION_CHOICES",
    "get_strategy",
    "all_strategies",
    "strategy_names",
    "thesis_strategies",
]

#: Allowed values of every strategy option (the first one is the library default).
OPTION_CHOICES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"saturation": tuple(SATURATION), "psi_shape": tuple(PSI_SHAPE)}
)

#: Builds one reference mode filter: (model, Q, R, filter settings, options) -> filter.
ReferenceBuilder = Callable[
    [EHAModeModel, NDArray[np.float64], NDArray[np.float64], FilterSettings, Mapping[str, Any]], Any
]
#: Strategy-specific arguments of the fast kernel: (filter settings, options) -> tuple.
KernelArguments = Callable[[FilterSettings, Mapping[str, Any]], tuple[Any, ...]]


@dataclass(frozen=True)
class Strategy:
    """One FDD strategy: how to build, run and judge its bank of mode filters.

    Parameters
    ----------
    name : str
        Identifier used by the CLI, the files and the summaries (lower case, ``-``).
    label : str
        Name for tables and plots.
    measurement : MeasurementModel
        What its filters measure (z, H, the R key).
    build_reference : callable
        ``(model, Q, R, filter_settings, options) -> mode filter`` with a
        ``step(state, u, z) -> (state, StepInfo)`` method (NumPy reference).
    fast_kernel : str
        Name of the bank kernel in :mod:`ehafdd.filters._fast`; it is called as
        ``kernel(z, omega, coeffs, act, scheme, n_substeps, Q, R, Pi, interacting,
        *fast_arguments(...), X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)``.
    fast_arguments : callable
        ``(filter_settings, options) -> tuple`` of the kernel's strategy-specific arguments.
    nis_dof : int
        Degrees of freedom of the NIS of a consistent filter (the measurement dimension).
    settings : mapping
        Fixed choices of the strategy (e.g. ``{"boundary": "vbl", "psi": "psi_max"}``).
    defaults : mapping
        The options it reads (keys of :data:`OPTION_CHOICES`) and their default values.
    in_thesis : bool
        Run by ``reproduce`` by default (a strategy of the thesis tables).
    color : str
        Matplotlib colour of its curves in the report.
    description : str
        One line for ``--help`` texts and the docs.

    Notes
    -----
    Equality and hashing use ``name``, ``label``, ``measurement`` and ``nis_dof``
    (the callables and mappings are not compared).
    """

    name: str
    label: str
    measurement: MeasurementModel
    build_reference: ReferenceBuilder = field(compare=False, repr=False)
    fast_kernel: str = field(compare=False)
    fast_arguments: KernelArguments = field(compare=False, repr=False)
    nis_dof: int
    settings: Mapping[str, Any] = field(default_factory=dict, compare=False)
    defaults: Mapping[str, Any] = field(default_factory=dict, compare=False)
    in_thesis: bool = field(default=False, compare=False)
    color: str = field(default="tab:gray", compare=False)
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip().lower() or " " in self.name:
            raise ParameterError(f"strategy name must be lower case without spaces, got {self.name!r}")
        if not isinstance(self.measurement, MeasurementModel):
            raise ParameterError(f"strategy {self.name}: measurement must be a MeasurementModel")
        if int(self.nis_dof) != self.measurement.dim:
            raise ParameterError(
                f"strategy {self.name}: nis_dof {self.nis_dof} differs from the measurement dimension "
                f"{self.measurement.dim}"
            )
        for k, v in self.defaults.items():
            if k not in OPTION_CHOICES:
                raise ParameterError(f"strategy {self.name}: unknown option {k!r} (known: {', '.join(OPTION_CHOICES)})")
            if v not in OPTION_CHOICES[k]:
                raise ParameterError(f"strategy {self.name}: {k} default must be one of {OPTION_CHOICES[k]}, got {v!r}")
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        object.__setattr__(self, "defaults", MappingProxyType(dict(self.defaults)))

    @property
    def measurement_kind(self) -> str:
        """Key of the measurement model (``'ekf'`` or ``'svsf'``; selects z and R)."""
        return self.measurement.key

    @property
    def measurement_dim(self) -> int:
        """Number of measured channels m."""
        return self.measurement.dim

    def options(self, **given: Any) -> dict[str, Any]:
        """The options this strategy reads: ``defaults`` updated by ``given`` (others ignored), validated.

        Parameters
        ----------
        **given
            Option values, e.g. ``saturation='all'``; ``None`` keeps the default.

        Raises
        ------
        ParameterError
            A value outside :data:`OPTION_CHOICES`.
        """
        for k, v in given.items():
            if k not in OPTION_CHOICES:
                raise ParameterError(f"unknown strategy option {k!r} (known: {', '.join(OPTION_CHOICES)})")
            if v is not None and v not in OPTION_CHOICES[k]:
                raise ParameterError(f"{k} must be one of {', '.join(repr(c) for c in OPTION_CHOICES[k])}, got {v!r}")
        out = dict(self.defaults)
        out.update({k: v for k, v in given.items() if k in out and v is not None})
        return out

    def measurement_noise_cov(self, filters: FilterSettings, filtered: bool) -> NDArray[np.float64]:
        """R of the parameter file for this strategy's measurement model.

        Parameters
        ----------
        filters : FilterSettings
        filtered : bool
            Filtered or unfiltered measurements (Section 6 gives an R for each).
        """
        return np.array(filters.measurement_cov(self.measurement.key, filtered))

    def kernel(self, orifice: bool = False) -> Callable[..., None]:
        """The numba kernel of the bank (imports :mod:`ehafdd.filters._fast`, compiling on first use).

        Parameters
        ----------
        orifice : bool
            The twin for banks whose leakage law has the orifice term (``fast_kernel + '_orifice'``).
        """
        from .filters import _fast

        return getattr(_fast, self.fast_kernel + ("_orifice" if orifice else ""))  # type: ignore[no-any-return]


# --------------------------------------------------------------------------- the thesis strategies


def _build_ekf(
    model: EHAModeModel, Q: NDArray, R: NDArray, filters: FilterSettings, options: Mapping[str, Any]
) -> ExtendedKalmanFilter:
    return ExtendedKalmanFilter(model, Q, R, np.array(measurement_model("ekf").matrix))


def _ekf_arguments(filters: FilterSettings, options: Mapping[str, Any]) -> tuple[Any, ...]:
    return ()


def _svsf_builder(boundary: str, psi_field: str) -> ReferenceBuilder:
    def build(model: EHAModeModel, Q: NDArray, R: NDArray, filters: FilterSettings, options: Mapping[str, Any]) -> SVSF:
        return SVSF(
            model, Q, R,
            boundary=boundary,  # type: ignore[arg-type]
            psi=np.array(getattr(filters, psi_field)), memory=filters.svsf_memory,
            saturation=options["saturation"], psi_shape=options["psi_shape"],
            measurement_matrix=np.array(measurement_model("svsf").matrix),
        )  # fmt: skip

    return build


def _svsf_arguments(boundary: str, psi_field: str) -> KernelArguments:
    code = {"fbl": 0, "vbl": 1}[boundary]

    def arguments(filters: FilterSettings, options: Mapping[str, Any]) -> tuple[Any, ...]:
        return (
            code,
            np.ascontiguousarray(np.array(getattr(filters, psi_field), dtype=float)),
            float(filters.svsf_memory),
            OPTION_CHOICES["saturation"].index(options["saturation"]),
            OPTION_CHOICES["psi_shape"].index(options["psi_shape"]),
        )

    return arguments


_SVSF_DEFAULTS = {"saturation": "element", "psi_shape": "matrix"}

# --------------------------------------------------------------------------- beyond the thesis

#: Sigma-point parameters of the IMM-UKF (alpha, beta, kappa): points at +-2 standard
#: deviations (n + lambda = 4), all weights positive.
UKF_SIGMA = {"alpha": 1.0, "beta": 2.0, "kappa": 0.0}
#: Boundary layer of the IMM-SIF: ``delta_scale`` times the FBL widths of the parameter file.
SIF_DELTA_FIELD = "psi_fbl"
SIF_DELTA_SCALE = 1.0
SIF_LAYER: Mapping[str, Any] = {"delta": SIF_DELTA_FIELD, "delta_scale": SIF_DELTA_SCALE}


def _build_ukf(
    model: EHAModeModel, Q: NDArray, R: NDArray, filters: FilterSettings, options: Mapping[str, Any]
) -> UnscentedKalmanFilter:
    return UnscentedKalmanFilter(model, Q, R, np.array(measurement_model("ekf").matrix), **UKF_SIGMA)


def _ukf_arguments(filters: FilterSettings, options: Mapping[str, Any]) -> tuple[Any, ...]:
    return (sigma_weights(4, UKF_SIGMA["alpha"], UKF_SIGMA["beta"], UKF_SIGMA["kappa"]).kernel_vector(),)


def _sif_delta(filters: FilterSettings) -> NDArray[np.float64]:
    return np.ascontiguousarray(np.array(getattr(filters, SIF_DELTA_FIELD), dtype=float) * SIF_DELTA_SCALE)


def _build_sif(
    model: EHAModeModel, Q: NDArray, R: NDArray, filters: FilterSettings, options: Mapping[str, Any]
) -> SlidingInnovationFilter:
    return SlidingInnovationFilter(model, Q, R, _sif_delta(filters), np.array(measurement_model("svsf").matrix))


def _sif_arguments(filters: FilterSettings, options: Mapping[str, Any]) -> tuple[Any, ...]:
    return (_sif_delta(filters),)


_REGISTRY: tuple[Strategy, ...] = (
    Strategy(
        name="imm-ekf",
        label="IMM-EKF",
        measurement=measurement_model("ekf"),
        build_reference=_build_ekf,
        fast_kernel="run_imm_ekf",
        fast_arguments=_ekf_arguments,
        nis_dof=2,
        in_thesis=True,
        color="tab:blue",
        description="IMM of extended Kalman filters on position and pressure (eq. 6-6)",
    ),
    Strategy(
        name="imm-svsf-fbl",
        label="IMM-SVSF (FBL)",
        measurement=measurement_model("svsf"),
        build_reference=_svsf_builder("fbl", "psi_fbl"),
        fast_kernel="run_imm_svsf",
        fast_arguments=_svsf_arguments("fbl", "psi_fbl"),
        nis_dof=4,
        settings={"boundary": "fbl", "psi": "psi_fbl"},
        defaults=_SVSF_DEFAULTS,
        in_thesis=True,
        color="tab:orange",
        description="IMM of SVSFs with a fixed boundary layer on all four states (eq. 6-7)",
    ),
    Strategy(
        name="imm-svsf-vbl",
        label="IMM-SVSF (VBL)",
        measurement=measurement_model("svsf"),
        build_reference=_svsf_builder("vbl", "psi_max"),
        fast_kernel="run_imm_svsf",
        fast_arguments=_svsf_arguments("vbl", "psi_max"),
        nis_dof=4,
        settings={"boundary": "vbl", "psi": "psi_max"},
        defaults=_SVSF_DEFAULTS,
        in_thesis=True,
        color="tab:green",
        description="IMM of SVSFs with a varying boundary layer on all four states (eq. 6-7)",
    ),
    Strategy(
        name="imm-ukf",
        label="IMM-UKF",
        measurement=measurement_model("ekf"),
        build_reference=_build_ukf,
        fast_kernel="run_imm_ukf",
        fast_arguments=_ukf_arguments,
        nis_dof=2,
        settings=UKF_SIGMA,
        color="tab:purple",
        description="IMM of unscented Kalman filters on position and pressure (eq. 6-6)",
    ),
    Strategy(
        name="imm-sif",
        label="IMM-SIF",
        measurement=measurement_model("svsf"),
        build_reference=_build_sif,
        fast_kernel="run_imm_sif",
        fast_arguments=_sif_arguments,
        nis_dof=4,
        settings=SIF_LAYER,
        color="tab:brown",
        description="IMM of sliding innovation filters on all four states (eq. 6-7)",
    ),
)
_BY_NAME: Mapping[str, Strategy] = MappingProxyType({s.name: s for s in _REGISTRY})
if len(_BY_NAME) != len(_REGISTRY):  # pragma: no cover - a registry edit error
    raise RuntimeError("duplicate strategy names in the registry")


def all_strategies() -> tuple[Strategy, ...]:
    """Every registered strategy, in registry order (the order of tables and plots)."""
    return _REGISTRY


def strategy_names() -> tuple[str, ...]:
    """Names of every registered strategy, in registry order (e.g. for CLI ``choices``)."""
    return tuple(s.name for s in _REGISTRY)


def thesis_strategies() -> tuple[str, ...]:
    """Names of the strategies with thesis tables (run by ``reproduce`` by default)."""
    return tuple(s.name for s in _REGISTRY if s.in_thesis)


def get_strategy(name: str | Strategy) -> Strategy:
    """The registered strategy called ``name`` (a :class:`Strategy` is returned as is).

    Parameters
    ----------
    name : str or Strategy

    Raises
    ------
    ParameterError
        Unknown name; the message lists the known names and suggests the closest one.

    Examples
    --------
    >>> get_strategy("imm-ekf").nis_dof
    2
    >>> get_strategy("imm-svsf-vbl").measurement_kind
    'svsf'
    """
    if isinstance(name, Strategy):
        return name
    s = _BY_NAME.get(name) if isinstance(name, str) else None
    if s is not None:
        return s
    hint = ""
    if isinstance(name, str):
        close = difflib.get_close_matches(name.strip().lower(), list(_BY_NAME), n=1, cutoff=0.5)
        if close:
            hint = f"; did you mean {close[0]!r}?"
    raise ParameterError(f"unknown strategy {name!r} (choose from {', '.join(_BY_NAME)}){hint}")
