"""Configuration: shipped design, merging, --set, and every error case (exit 2)."""

import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from windrower_verify.cli import main
from windrower_verify.config import ConfigError, assumptions, default_params, known_keys, load_config


def test_paper_values_ship(params):
    # interface.md: the gain keys and the paper's values
    assert params.current.kpi == 9.4 and params.current.zero == -0.276 and params.current.sample_time == 0.01
    assert params.cylinder.sample_time == 0.05
    assert (params.cylinder.delta1, params.cylinder.delta2, params.cylinder.delta3) == (3.0, 1.5, 1.5)
    assert params.cylinder.branch1.kcp == 35.1 and params.cylinder.branch4.kcp == 35.1
    assert (params.velocity.kp, params.velocity.tau_i, params.velocity.tau_d) == (0.15, 1.0, 0.4)


def test_params_are_frozen(params):
    with pytest.raises(AttributeError):
        params.current.kpi = 3.0
    assert isinstance(params.current.filter_den, tuple)


def test_every_assumption_names_a_key_and_gives_a_reason():
    a = assumptions()
    keys = set(known_keys())
    assert len(a) >= 20
    for k, why in a.items():
        assert k in keys, k
        assert len(why) > 20, k
    # the values the issue names as unprinted are all marked
    for k in ("current.plant_gain", "cylinder.plant.ka1", "cylinder.plant.ka3", "cylinder.valve.i_ap",
              "cylinder.branch2.kcp", "cylinder.branch3.kcp", "velocity.sample_time",
              "cylinder.plant.ka1_rel_uncertainty"):
        assert k in a, k


def test_partial_file_merges_over_defaults(write):
    p = load_config(write("[current]\nkpi = 12\n"))
    assert p.current.kpi == 12.0 and p.current.zero == -0.276 and p.cylinder.branch1.kcp == 35.1


def test_set_overrides_file(write):
    p = load_config(write("[current]\nkpi = 12\n"), ["current.kpi=13.5", "cylinder.branch2.kcp=11"])
    assert p.current.kpi == 13.5 and p.cylinder.branch2.kcp == 11.0


def _err(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err


def test_malformed_toml_names_file_and_line(write, capsys):
    f = write("[current]\nkpi = 9.4\nzero = = 3\n")
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert f"{f}:3" in err and "malformed TOML" in err


def test_unknown_key_with_did_you_mean(write, capsys):
    f = write("[current]\nkpi = 9.4\n\n[cylinder.branch1]\nkpc = 30\n")
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert f"{f}:5" in err and "cylinder.branch1.kpc" in err and "did you mean 'cylinder.branch1.kcp'" in err


def test_wrong_type(write, capsys):
    f = write('[velocity]\nkp = "fast"\n')
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert f"{f}:2" in err and "velocity.kp" in err and "expected a number" in err


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite(write, capsys, value):
    f = write(f"[current]\nkpi = {value}\n")
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert f"{f}:2" in err and "current.kpi" in err and "finite" in err


@pytest.mark.parametrize("key", ["current.sample_time", "cylinder.sample_time", "velocity.sample_time"])
@pytest.mark.parametrize("value", ["0", "-0.01"])
def test_non_positive_sample_time(capsys, key, value):
    err = _err(capsys, ["analyze", "--set", f"{key}={value}"])
    assert "--set" in err and key in err and "sample time > 0" in err


@pytest.mark.parametrize("toml,key", [
    ("[cylinder.branch2]\nzero = 0.9\n", "cylinder.branch2.zero"),    # zero right of pole 0.8
    ("[cylinder.branch3]\npole = 1.2\n", "cylinder.branch3.pole"),    # acp < -1
    ("[cylinder.branch1]\nzero = -1.5\n", "cylinder.branch1.zero"),   # bcp > 1
])
def test_compensator_outside_eq4_domain(write, capsys, toml, key):
    f = write(toml)
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert key in err and "Eq. 4" in err and f"{f}:" in err


def test_missing_file(capsys, tmp_path):
    err = _err(capsys, ["analyze", "--config", str(tmp_path / "nope.toml")])
    assert "nope.toml" in err and "not found" in err


def test_bad_set_syntax(capsys):
    err = _err(capsys, ["analyze", "--set", "current.kpi"])
    assert "KEY=VALUE" in err


def test_table_given_a_value(write, capsys):
    f = write("current = 3\n")
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert "current" in err and "table" in err


def test_user_file_cannot_set_assumptions(write, capsys):
    f = write('[assumptions]\n"current.kpi" = "because"\n')
    err = _err(capsys, ["analyze", "--config", str(f)])
    assert "assumptions" in err


_keys = known_keys()
_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.booleans(),
                    st.text(max_size=5), st.lists(st.floats(-10, 10), max_size=3))


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(_keys + ["current.kpx", "bogus", "cylinder.branch9.kcp"]), _values, max_size=4),
       st.text(max_size=30))
def test_fuzz_loader_valid_or_clean_error(tmp_path, entries, junk):
    """Whatever the file holds, the loader returns a valid tree or raises ConfigError (exit 2)."""
    body = "\n".join(f'{k} = {_toml_value(v)}' for k, v in entries.items())
    f = tmp_path / "fuzz.toml"
    f.write_text(body + ("\n" + junk if junk.strip().startswith("#") else ""), encoding="utf-8")
    try:
        p = load_config(f)
    except ConfigError as exc:
        assert str(f) in str(exc)
        return
    # a valid tree: every value finite and sample times positive
    for k in ("current.sample_time", "cylinder.sample_time", "velocity.sample_time"):
        assert p.get_path(k) > 0
    assert -1 <= p.cylinder.branch1.zero < p.cylinder.branch1.pole <= 1


def test_fuzz_through_main_exits_2_not_traceback(write, capsys):
    for text in ["[current\nkpi=1", "kpi = 1", "[velocity]\ntau_i = -1\n", "[current]\nfilter_den = []\n",
                 "[current]\nfilter_den = [1, \"a\"]\n", "\x00\x01"]:
        f = write(text)
        assert main(["claims", "--config", str(f)]) == 2
        assert "Traceback" not in capsys.readouterr().err
