"""One vocabulary: the names and units of docs/vocabulary.md against the public API."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

DOC = (Path(__file__).parents[1] / "docs" / "vocabulary.md").read_text()


def _table(heading: str) -> list[list[str]]:
    block = DOC.split(f"## {heading}", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in block.splitlines() if ln.startswith("| ") and not ln.startswith("|---")]
    return [[c.strip().strip("`") for c in r.strip("|").split("|")] for r in rows[1:]]


SIGNALS = {r[0]: r[1] for r in _table("Signals")}
PARAMS = _table("Parameters")
DEPRECATED = {r[0]: r[1] for r in _table("Deprecated")}
#: unit of the table -> suffix of a file key
SUFFIX = {
    "m^3/rad": "m3_per_rad", "m^2": "m2", "m^3": "m3", "kg": "kg", "Pa": "pa", "s": "s",
    "m^3/(s Pa)": "m3_per_s_pa", "m^3/(s Pa^0.5)": "m3_per_s_sqrt_pa", "m^3/s": "m3_per_s", "V": "volts", "N s^2/m^2": "n_s2_per_m2",
    "N s/m": "n_s_per_m", "N": "n", "1": "",
}  # fmt: skip
#: synonyms that must not come back as public names of the quantities above
FORBIDDEN = {"omega", "omega_rad_s", "velocity_true_m_s", "speed", "dp", "delta_p"}


def test_simulator_columns_and_units():
    from ehafdd.plant import COLUMNS, TRUE_COLUMNS, UNITS

    for c in COLUMNS + TRUE_COLUMNS:
        assert c in SIGNALS, c
        assert UNITS[c] == SIGNALS[c], (c, UNITS[c], SIGNALS[c])


def test_identification_columns():
    from ehafdd.identify import lumped_run, steady_windows
    from ehafdd.params import default_params

    p = default_params()
    om = np.r_[np.full(25000, 50.0), np.full(25000, 80.0)]
    run = lumped_run(om, p.condition(1), p.actuator)
    assert np.array_equal(run["velocity_m_s"], run["velocity_true_m_s"])  # true, as in the simulator
    pts = steady_windows(run)
    for c in list(run.columns) + list(pts.columns):
        assert c in SIGNALS or c in DEPRECATED, c
    assert np.array_equal(pts["omega_cmd"], pts["omega_rad_s"])


def test_parameter_keys_fields_units_and_ranges():
    from ehafdd.params import ACTUATOR_KEYS, FRICTION_KEYS, LEAKAGE_KEYS, RANGES

    rows = {r[0]: r for r in PARAMS}
    pairs = [("actuator.", "ActuatorParams.", ACTUATOR_KEYS), ("leakage.*.", "LeakageLevel.", LEAKAGE_KEYS),
             ("friction.*.", "FrictionLevel.", FRICTION_KEYS)]  # fmt: skip
    seen = set()
    for prefix, cls, keys in pairs:
        for field, key in keys.items():
            row = rows[prefix + key]
            seen.add(prefix + key)
            assert row[1] == cls + field
            unit = row[2]
            assert key == (field + "_" + SUFFIX[unit] if field != "valve_volts" else "valve_volts"), (key, unit)
            lo, hi, runit = RANGES[prefix + key]
            assert runit == unit
            assert row[3] == f"{lo:g} .. {hi:g}"
    assert set(RANGES) - seen == {"filters.svsf_memory"}


def test_state_bounds_table():
    from ehafdd.params import PSI_MAX, STATE_MAX, STATE_NAMES, STATE_UNITS

    rows = _table("Parameters")  # the state table follows in the same section
    block = DOC.split("| state |", 1)[1].split("\n\n", 1)[0]
    got = [[c.strip() for c in ln.strip("|").split("|")] for ln in block.splitlines()[2:]]
    assert rows and len(got) == 4
    for i, r in enumerate(got):
        assert r == [STATE_NAMES[i], STATE_UNITS[i], f"{STATE_MAX[i]:g}", f"{STATE_MAX[i] ** 2:g}", f"{PSI_MAX[i]:g}"]


PUBLIC_MODULES = ["ehafdd.params", "ehafdd.identify", "ehafdd.scenarios", "ehafdd.sweep", "ehafdd.plant"]


@pytest.mark.parametrize("modname", PUBLIC_MODULES)
def test_no_synonyms_in_public_names(modname):
    import importlib

    mod = importlib.import_module(modname)
    bad = []
    for name in getattr(mod, "__all__", []):
        obj = getattr(mod, name)
        if dataclasses.is_dataclass(obj):
            bad += [f"{name}.{f.name}" for f in dataclasses.fields(obj) if f.name in FORBIDDEN]
        elif inspect.isfunction(obj):
            bad += [f"{name}({p})" for p in inspect.signature(obj).parameters if p in FORBIDDEN]
    assert not bad, bad


def test_deprecated_names_are_documented_once():
    assert not set(DEPRECATED) & set(SIGNALS)
    for new in DEPRECATED.values():
        assert new in SIGNALS or re.fullmatch(r"[a-z_]+", new)
