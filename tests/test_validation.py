"""Bad input gets one clear line: the table of docs/validation.md, at the library and the CLI, and fuzzed.

Every row of ``bench.bad_inputs.BAD_INPUTS`` must raise ``hoverform.ConfigError``
naming its field (from the config or from ``hoverform.validate``), and make
``python -m bench <override>`` exit 2 with one line naming the field and no
sweep folder (``bench.app.main`` in this process). Hypothesis then feeds random
bad values of random types to random fields: ConfigError, never another
exception; and random valid configs pass.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import hoverform
from bench import bad_inputs
from hoverform.config import MpcConfig, RunConfig, ScenarioConfig, from_dict, to_dict
from hoverform.errors import ConfigError
from hoverform.vehicle import PRESETS

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "validation.md"


# --------------------------------------------------------------------------- the table


@pytest.mark.parametrize("row", bad_inputs.LIB_INPUTS, ids=lambda b: b.id)
def test_library_rejects(row):
    exc = bad_inputs.library_error(row)
    assert isinstance(exc, ConfigError), f"{type(exc).__name__}: {exc}"
    text = str(exc)
    assert exc.field == row.field and text.startswith(f"{row.field}=") and "\n" not in text, text
    assert f"{row.field}={exc.value!r}: " in text and exc.why


@pytest.mark.parametrize("row", bad_inputs.CLI_INPUTS, ids=lambda b: b.id)
def test_cli_rejects(row, tmp_path):
    ok, text = bad_inputs.cli_verdict(row, tmp_path / "sweep")
    assert ok, text
    assert text.startswith("bench: error: ") and row.expected_cli in text
    assert not (tmp_path / "sweep").exists()


def test_every_row_is_checked_somewhere_and_ids_are_unique():
    ids = [b.id for b in bad_inputs.BAD_INPUTS]
    assert len(ids) == len(set(ids))
    assert all(b.run is not None or b.overrides for b in bad_inputs.BAD_INPUTS)
    # the rows the issue lists, by the field they name
    fields = {b.field for b in bad_inputs.BAD_INPUTS}
    for f in ("scenario.radius", "mpc.horizon", "mpc.sample_time", "reference.u_ref", "vehicle.m", "scenario.goal",
              "mpc.n_points", "velocity_updater.t2", "velocity_updater.K1", "velocity_updater.K2",
              "formation.spacing", "vehicle.tau1_max", "solver.name"):
        assert f in fields, f


def test_docs_table_lists_every_row_with_its_override_error_and_tests():
    lines = [line for line in DOC.read_text(encoding="utf-8").splitlines() if line.startswith("| ")]
    for b in bad_inputs.BAD_INPUTS:
        row = [line for line in lines if line.startswith(f"| {b.what} |")]
        assert len(row) == 1, b.id
        cells = [c.strip() for c in row[0].strip("|").split(" | ")]
        assert cells[1] == (f"`{' '.join(b.overrides)}`" if b.overrides else f"`from_dict({json.dumps(b.run)})`")
        assert cells[2].startswith(f"`{b.field}=" if b.run is not None else "`"), cells[2]
        tests = ([f"`test_library_rejects[{b.id}]`"] if b.run is not None else []) + (
            [f"`test_cli_rejects[{b.id}]`"] if b.overrides else [])
        assert cells[3] == ", ".join(tests)
    assert len([line for line in lines if "test_" in line]) == len(bad_inputs.BAD_INPUTS)


def test_a_plugin_whose_package_is_missing_is_named_and_unregistered_after():
    from hoverform.solvers import REGISTRY

    row = next(b for b in bad_inputs.BAD_INPUTS if b.id == "solver-missing-package")
    exc = bad_inputs.library_error(row)
    assert isinstance(exc, ConfigError) and "not installed" in exc.why and "hoverform_ghost_backend" in exc.why
    assert "ghost" not in REGISTRY


# --------------------------------------------------------------------------- fuzzing

BASE = to_dict(RunConfig())

REAL_POS = ["scenario.radius", "scenario.lead_in", "scenario.lead_out", "reference.u_ref", "reference.start_speed",
            "reference.transition", "mpc.horizon", "mpc.sample_time", "mpc.sdot_min", "vehicle.m", "vehicle.Iz",
            "vehicle.du", "vehicle.dv", "vehicle.dr", "vehicle.tau1_max", "vehicle.tau2_max", "formation.spacing",
            "velocity_updater.t1", "velocity_updater.t2", "velocity_updater.K1_c", "solver.tol",
            "plant.mass_scale", "plant.drag_scale"]
REAL_NONNEG = ["scenario.line_start_s", "mpc.K_d", "mpc.K_u", "mpc.K_U", "mpc.K_dd", "mpc.K_p", "vehicle.tau1_min",
               "velocity_updater.factor_min", "plant.position_noise"]
NULLABLE_POS = ["mpc.time_horizon", "solver.time_cap", "velocity_updater.factor_max", "reference.kink_speed"]
REAL_OR_LIST = ["velocity_updater.K1", "velocity_updater.K2"]
INTS = {"mpc.n_points": 2, "formation.size": 1, "solver.max_iter": 1, "solver.max_failures": 1,
        "plant.substeps": 1, "max_steps": 1}
CHOICES = ["mpc.formulation", "mpc.nodes", "mpc.decomposition", "reference.offset", "formation.kind",
           "scenario.initial", "velocity_updater.error", "reference.speed", "mpc.input_scale"]
BOOLS = ["mpc.warm_start", "velocity_updater.enabled", "scenario.fit_formation", "mpc.collocate_initial",
         "velocity_updater.slow_shape"]
NULLABLE_BOOLS = ["mpc.collocate_initial"]     # None: each formulation's measured choice
POSES = ["scenario.start", "scenario.goal"]
NAMES = ["scenario.name", "vehicle.name", "vehicle.source", "solver.name", "solver.label", "mpc.name",
         "velocity_updater.name"]
EVENTS = ["scenario.impulses", "scenario.failures"]
MAPPINGS = ["solver.options"]
GROUPS = [k for k, v in BASE.items() if isinstance(v, dict)]
LEAVES = (REAL_POS + REAL_NONNEG + NULLABLE_POS + REAL_OR_LIST + list(INTS) + CHOICES + BOOLS + POSES + NAMES
          + EVENTS + MAPPINGS)


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict) and k != "options":
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield prefix + k


ALL_LEAVES = sorted(_leaves(BASE))


def test_the_fuzzed_fields_are_every_field_of_the_config():
    new = sorted(set(ALL_LEAVES) - set(LEAVES))
    assert not new, f"classify the new config fields {new} above (their kind of value) to fuzz them"
    assert sorted(LEAVES) == ALL_LEAVES


def with_value(path: str, value) -> dict:
    d = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = d
    for p in parents:
        node = node[p]
    node[last] = value
    return d


def outcome(d):
    """None if ``d`` is a valid config, else the ConfigError; any other exception propagates."""
    try:
        hoverform.validate(from_dict(d))
    except ConfigError as exc:
        assert "\n" not in str(exc) and exc.field, str(exc)
        return exc
    return None


FLOATS = st.one_of(st.sampled_from([0.0, -0.0, -1.0, 1e-300, 5e-324, 1e300, -1e300, math.nan, math.inf, -math.inf,
                                    1e9, 2.0 ** 53]),
                   st.floats(-10.0, 10.0))
INTEGERS = st.one_of(st.integers(-5, 50), st.sampled_from([10**12, -10**12, 2**63, 100_001]))
SCALARS = st.one_of(st.none(), st.booleans(), INTEGERS, FLOATS, st.text(max_size=6))
JUNK = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                    max_leaves=6)
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(path=st.sampled_from(ALL_LEAVES + GROUPS), value=JUNK)
@example(path="vehicle.du", value=5e-324)       # du/m underflowed to 0: the braking ramp divided by it
def test_any_value_in_any_field_is_valid_or_a_config_error(path, value):
    outcome(with_value(path, value))


@FUZZ
@given(group=st.sampled_from(GROUPS + [None]), key=st.text(min_size=1, max_size=6), value=JUNK)
def test_unknown_keys_are_config_errors_naming_them(group, key, value):
    d = copy.deepcopy(BASE)
    node = d if group is None else d[group]
    if key in node:
        return
    node[key] = value
    exc = outcome(d)
    assert exc is not None and exc.field.endswith(key) and exc.why == "unknown field"


@FUZZ
@given(top=JUNK.filter(lambda v: not isinstance(v, dict)))
def test_a_config_that_is_not_a_mapping_is_a_config_error(top):
    with pytest.raises(ConfigError):
        from_dict(top)


WRONG_TYPE = st.one_of(st.text(max_size=6), st.lists(SCALARS, max_size=3),
                       st.dictionaries(st.text(max_size=3), SCALARS, max_size=2))


def _bad_for(path: str):
    """Values that are wrong for ``path`` whatever the other fields hold."""
    if path in REAL_POS:
        return st.one_of(WRONG_TYPE, st.none(), st.booleans(), st.sampled_from([math.nan, math.inf, -math.inf]),
                         st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
    if path in REAL_NONNEG:
        return st.one_of(WRONG_TYPE, st.none(), st.booleans(), st.sampled_from([math.nan, math.inf]),
                         st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False))
    if path in NULLABLE_POS:
        return st.one_of(WRONG_TYPE, st.booleans(), st.sampled_from([math.nan, -math.inf]),
                         st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
    if path in REAL_OR_LIST:
        return st.one_of(st.text(max_size=6), st.none(), st.booleans(), st.just([]), st.just(math.nan),
                         st.lists(st.text(min_size=1, max_size=3), min_size=1, max_size=3),
                         st.dictionaries(st.text(max_size=3), SCALARS, max_size=2))
    if path in INTS:
        return st.one_of(WRONG_TYPE, st.none(), st.booleans(), st.integers(max_value=INTS[path] - 1),
                         st.floats(allow_nan=True).filter(lambda f: not (math.isfinite(f) and f.is_integer())))
    if path in CHOICES:
        return st.one_of(st.text(max_size=8), SCALARS, st.lists(SCALARS, max_size=2)).filter(
            lambda v: v not in ("spatial", "time", "lgl", "cgl", "lgr", "lg", "radau", "central", "per_vehicle", "exact",
                                "approximated", "triangle", "line", "wedge", "grid", "column", "formation",
                                "ekc", "along_track", "rigid", "thesis", "si", "actuator"))
    if path in BOOLS:
        return SCALARS.filter(lambda v: not isinstance(v, bool) and not (v is None and path in NULLABLE_BOOLS))
    if path in POSES:
        return st.one_of(SCALARS, st.lists(FLOATS, max_size=5).filter(lambda v: len(v) != 3),
                         st.tuples(st.text(max_size=2), FLOATS, FLOATS),
                         st.tuples(FLOATS, st.sampled_from([math.nan, math.inf, 1e10]), FLOATS))
    if path in NAMES:
        return st.one_of(st.none(), st.booleans(), INTEGERS, FLOATS, st.lists(SCALARS, max_size=2),
                         st.dictionaries(st.text(max_size=3), SCALARS, max_size=2))
    if path in EVENTS:
        return st.one_of(SCALARS.filter(lambda v: v is not None), st.dictionaries(st.text(max_size=3), SCALARS),
                         st.lists(SCALARS, min_size=1, max_size=2),
                         st.lists(st.dictionaries(st.sampled_from(["craft", "at_s", "direction", "magnitude", "x"]),
                                                  SCALARS, max_size=3), min_size=1, max_size=2))
    if path in MAPPINGS:
        return st.one_of(SCALARS, st.lists(SCALARS, max_size=2))
    raise KeyError(path)


@st.composite
def bad_field(draw):
    path = draw(st.sampled_from(LEAVES))
    return path, draw(_bad_for(path))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=bad_field())
def test_a_bad_value_is_a_config_error_naming_its_field(case):
    path, value = case
    exc = outcome(with_value(path, value))
    assert exc is not None, f"{path}={value!r} was accepted"
    assert exc.field == path or exc.field.startswith((f"{path}[", f"{path}.")), f"{path}={value!r}: {exc}"


@st.composite
def valid_config(draw):
    """Random configs inside a box that is valid by construction."""
    u = st.floats
    formulation = draw(st.sampled_from(["spatial", "time"]))
    kind = draw(st.sampled_from(["triangle", "line", "column"]))
    t2 = draw(u(0.05, 0.15))
    solver = draw(st.sampled_from([
        {"name": "ipopt"}, {"name": "sqp"},
        {"name": "fault", "options": {"rate": draw(u(0.0, 1.0)), "seed": draw(st.integers(0, 99)),
                                      "mode": draw(st.sampled_from(["fail", "nan"])),
                                      "fail_at": draw(st.lists(st.integers(0, 50), max_size=3))}}]))
    return {
        "scenario": {"radius": draw(u(1.5, 4.0)), "lead_in": draw(u(0.72, 1.5)), "lead_out": draw(u(0.72, 1.5)),
                     "goal": [draw(u(-3.0, 3.0)), draw(u(4.0, 9.0)), draw(u(2.6, 3.7))],
                     "initial": draw(st.sampled_from(["formation", "line"]))},
        "vehicle": to_dict(PRESETS[draw(st.sampled_from(sorted(PRESETS)))]),
        "formation": {"kind": kind, "size": 3 if kind == "triangle" else draw(st.integers(1, 3)),
                      "spacing": draw(u(0.3, 0.6))},
        "reference": {"u_ref": draw(u(0.15, 0.4)), "start_speed": draw(u(0.01, 0.09)),
                      "offset": draw(st.sampled_from(["exact", "approximated"]))},
        "mpc": {"formulation": formulation, "nodes": draw(st.sampled_from(["lgl", "cgl", "lgr"])),
                "n_points": draw(st.integers(2, 12)), "horizon": draw(u(0.2, 1.5)),
                "sample_time": draw(u(0.05, 0.4)), "warm_start": draw(st.booleans()),
                "K_u": draw(u(0.0, 2.0)), "K_dd": draw(u(0.0, 1.0)),
                "decomposition": "central" if formulation == "time" else draw(st.sampled_from(["central",
                                                                                               "per_vehicle"]))},
        "velocity_updater": {"t1": draw(u(0.2, 0.6)), "t2": t2, "K2": draw(u(0.0, 20.0)),
                             "error": draw(st.sampled_from(["ekc", "along_track"]))},
        "solver": solver,
        "plant": {"substeps": draw(st.integers(1, 20))},
        "max_steps": draw(st.integers(1, 5000)),
    }


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(d=valid_config())
def test_valid_configs_pass(d):
    exc = outcome(d)
    assert exc is None, f"{exc}"


@pytest.mark.parametrize("kw, field", [
    ({"scenario": ScenarioConfig(goal=(0.0, 0.0, 2 * math.pi))}, "scenario.goal"),   # equal to the start up to a turn
    ({"mpc": MpcConfig(nodes="radau", n_points=2)}, "mpc.n_points"),                 # radau needs 3 nodes
    ({"scenario": ScenarioConfig(lead_in=0.1)}, "scenario.lead_in"),                # shorter than the triangle behind V_c
])
def test_what_only_the_geometry_can_find_is_named_by_its_config_field(kw, field):
    """The geometry and numerics modules raise ArgumentError about their own arguments
    (goal, n, lead_in); the config layer (hoverform.validate) names the config field."""
    from hoverform.errors import ArgumentError

    with pytest.raises(ConfigError) as e:
        hoverform.validate(RunConfig(**kw))
    assert e.value.field == field and "\n" not in str(e.value)
    assert not isinstance(e.value, ArgumentError)
