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


# --------------------------------------------------------------------------- declared domains

from pathlib import Path  # noqa: E402

from windrower_verify.config import domains as D  # noqa: E402
from windrower_verify.config import load_policy  # noqa: E402
from windrower_verify.config.loader import paper_defaults, validate
from windrower_verify.config.shipped import shipped_flat  # noqa: E402


def test_every_shipped_key_has_a_declared_domain():
    shipped = set(known_keys())
    undeclared = sorted(shipped - set(D.DOMAINS))
    assert not undeclared, f"shipped keys without a domain in config/domains.py: {undeclared}"
    stale = sorted(set(D.DOMAINS) - shipped - D.ANNOUNCED)
    assert not stale, f"domains declared for keys that are not shipped: {stale}"
    for rule in D.RULES:
        for k in rule.keys:
            assert k in D.DOMAINS, (rule.text, k)


def test_shipped_values_lie_in_their_domains():
    flat = shipped_flat()
    for key, value in flat.items():
        D.check_value(key, value)           # raises ValueError when outside
    validate(paper_defaults(), source="<shipped>", lines={})
    assert isinstance(default_params().montecarlo.runs, int)


def test_domain_check_can_fail_for_every_bounded_key():
    """Each declared bound is live: just outside it the loader refuses the key, with its line."""
    for key, d in D.DOMAINS.items():
        if key not in set(known_keys()) or d.kind not in (D.REAL, D.INTEGER):
            continue
        for bound, side, is_open in ((d.lo, -1, d.lo_open), (d.hi, 1, d.hi_open)):
            if bound is None:
                continue
            outside = [bound + side * max(1.0, abs(bound)) * 1e-3 if d.kind == D.REAL else bound + side]
            if is_open:
                outside.append(bound)           # an open bound itself is outside
            for x in outside:
                with pytest.raises(ConfigError) as exc:
                    load_config(None, [f"{key}={x!r}"])
                assert exc.value.key == key and exc.value.file == "--set", (key, x, str(exc.value))


@pytest.mark.parametrize("text,key,words", [
    ("[velocity]\ninput_unit_mm = 0\n", "velocity.input_unit_mm", "> 0"),
    ("[velocity]\ndelay = 1e300\n", "velocity.delay", "[0, 60] s"),
    ("[sim]\nfine_step = 1e-300\n", "sim.fine_step", "[1e-05, 0.01] s"),
    ("[velocity]\ntau_i = 1e-300\n", "velocity.tau_i", "> 0"),
    ("[current]\nplant_gain = 1e300\n", "current.plant_gain", "(0, 1000]"),
    ("[cylinder]\nsample_time = 1e300\n", "cylinder.sample_time", "sample time"),
    ("[montecarlo]\nruns = -5\n", "montecarlo.runs", "integer"),
    ("[montecarlo]\nruns = 2.5\n", "montecarlo.runs", "integer"),
    ("[montecarlo]\nruns = 256.0\n", "montecarlo.runs", "integer"),
    ("[current]\nkpi = 1" + "0" * 400 + "\n", "current.kpi", "digits"),
    ("[specs]\nmin_gain_margin_db = -1e300\n", "specs.min_gain_margin_db", "[0, 60] dB"),
    ("[specs]\ndamping_tolerance = 1e300\n", "specs.damping_tolerance", "[0, 0.5]"),
    ("[sim.terrain]\nsegment_length = [1, 2, -3, 4, 5, 6]\n", "sim.terrain.segment_length", "element 2"),
    ("[sim]\nswitching = 1\n", "sim.switching", "boolean"),
])
def test_meaningless_values_exit_2_with_file_line_key(write, capsys, text, key, words):
    f = write(text)
    err = _err(capsys, ["claims", "--config", str(f)])
    assert f"{f}:2" in err and key in err and words in err, err


def test_integers_stay_integers(write):
    p = load_config(write("[montecarlo]\nruns = 12\n"))
    assert p.montecarlo.runs == 12 and isinstance(p.montecarlo.runs, int)
    assert isinstance(load_config(write("[current]\nkpi = 12\n")).current.kpi, float)


@pytest.mark.parametrize("text,line,key,words", [
    ("[curent]\n", 1, "curent", "did you mean 'current'"),
    ("[current]\nkpi = 1\n[cylinder.brnch1]\n", 3, "cylinder.brnch1", "did you mean 'cylinder.branch1'"),
    ("[current.kpi]\n", 1, "current.kpi", "single value"),
    ("[current]\nkpi = 1\nzero = 0.1\nkpi = 2\n", 4, "current.kpi", "set twice (first at line 2)"),
    ("[current]\nkpi = 1\n[current]\nzero = 0.1\n", 3, "current", "set twice (first at line 1)"),
    ("cylinder = { branch1 = { kcp = 1e9 } }\n", 1, "cylinder.branch1.kcp", "[-100000, 100000]"),
    ("[cylinder]\nsample_time = 0.05\nbranch2 = { kcp = 1, zero = 0.9 }\n", 3, "cylinder.branch2.zero", "Eq. 4"),
    ('"current.kpi" = 3\n', 1, "current.kpi", "quoted key"),
    ("# a comment\ncurent.kpi = 3\n", 2, "curent", "did you mean 'current'"),
    ("cylinder = { branch1 = { kcp = 1e9 } }\n[current]\nkpi = 'x'\n", 1, "cylinder.branch1.kcp", "[-100000"),
    ("[current]\nkpi = 'x'\n[cylinder.branch1]\nkcp = 1e9\n", 2, "current.kpi", "expected a number"),
])
def test_sections_duplicates_and_inline_tables_have_lines(write, text, line, key, words):
    f = write(text)
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    e = exc.value
    assert (e.file, e.line, e.key) == (str(f), line, key), str(e)
    assert words in str(e)


def test_cross_key_rule_blames_the_key_the_user_set(write):
    f = write("[current]\nkpi = 9\n\n[cylinder.branch2]\npole = 0.5\n")
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    e = exc.value
    assert (e.file, e.line, e.key) == (str(f), 5, "cylinder.branch2.pole")
    assert "cylinder.branch2.zero = 0.6 (shipped)" in str(e)
    # an override breaking the rule against a file value: the override is named, the file value's line given
    f = write("[cylinder.branch2]\nzero = 0.3\n")
    with pytest.raises(ConfigError) as exc:
        load_config(f, ["cylinder.branch2.pole=0.2"])
    e = exc.value
    assert (e.file, e.key) == ("--set", "cylinder.branch2.pole") and f"{f}:2" in str(e)
    # a rule over the delay in samples names the delay the user set
    with pytest.raises(ConfigError) as exc:
        load_config(write("[velocity]\ndelay = 10\n"))
    assert exc.value.key == "velocity.delay" and exc.value.line == 2 and "MAX_DELAY_SAMPLES" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["velocity.sample_time=0.001"])
    assert exc.value.key == "velocity.sample_time"


def test_field_path_is_bounded():
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["sim.terrain.segment_length=[10000, 10000, 10000, 1, 1, 1]"])
    assert exc.value.key == "sim.terrain.segment_length" and "MAX_PATH_LENGTH" in str(exc.value)


def test_sim_steps_are_bounded():
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["sim.terrain.duration=3000"])
    assert exc.value.key == "sim.terrain.duration" and "MAX_SIM_STEPS" in str(exc.value)


@pytest.mark.parametrize("item,words", [
    ("current.kpi=1\nvelocity.kp=3", "one line"),
    ("current.kpi=1\r", "one line"),
    ("current.kpi=1" + "0" * 400, "digits"),
    ("current.kpi=" + "[" * 1500, "nested too deeply"),
    ("current kpi=1", "dotted key"),
    ("current.kpi=", "expected a value"),
    ("current.kpi=1 2", "TOML value"),
    ("current.kpi=" + "x" * 5000, "MAX_OVERRIDE_CHARS"),
])
def test_set_parsing_refuses_what_it_cannot_read_whole(item, words):
    with pytest.raises(ConfigError) as exc:
        load_config(None, [item])
    assert words in str(exc.value) and exc.value.file == "--set", str(exc.value)


def test_set_bare_word_is_a_string_and_type_checked():
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["current.kpi=fast"])
    assert "expected a number" in str(exc.value) and "'fast'" in str(exc.value)


def test_non_regular_files_are_refused_without_blocking(tmp_path):
    import os
    fifo = tmp_path / "cfg.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError) as exc:
        load_config(fifo)
    assert "FIFO" in str(exc.value) and str(fifo) in str(exc.value)
    with pytest.raises(ConfigError, match="directory"):
        load_config(tmp_path)
    with pytest.raises(ConfigError, match="device"):
        load_config("/dev/null")


def test_deep_nesting_is_an_error(write):
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_config(write("a = " + "[" * 1500 + "]" * 1500 + "\n"))
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(write("[current]\nkpi = " + "1" * 5000 + "\n"))


# --------------------------------------------------------------------------- gate policy

def test_allow_specs_false_refuses_specs_in_file_and_set(write):
    f = write("[current]\nkpi = 9\n[specs]\ndamping_tolerance = 0.1\n")
    assert load_config(f).specs.damping_tolerance == 0.1          # analyses may read them
    with pytest.raises(ConfigError) as exc:
        load_config(f, allow_specs=False)
    assert exc.value.line == 3 and "--policy FILE" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        load_config(write("[specs]\n"), allow_specs=False)           # even an empty table
    assert "--policy" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        load_config(None, ["specs.min_gain_margin_db=0"], allow_specs=False)
    assert exc.value.file == "--set" and "--policy" in str(exc.value)


def test_policy_sets_only_specs_within_their_domains(write):
    pol = write("[specs]\nmin_gain_margin_db = 8.0\ndamping_tolerance = 0.02\n", name="policy.toml")
    assert load_policy(pol) == {"specs.min_gain_margin_db": 8.0, "specs.damping_tolerance": 0.02}
    p = load_config(write("[current]\nkpi = 9\n"), allow_specs=False, policy=pol)
    assert p.specs.min_gain_margin_db == 8.0 and p.current.kpi == 9.0
    for text, key in [("[current]\nkpi = 3\n", "current"),
                      ("[specs]\ndamping_tolerance = 1e300\n", "specs.damping_tolerance"),
                      ("[specs]\nmin_gain_margn_db = 3\n", "specs.min_gain_margn_db")]:
        bad = write(text, name="bad_policy.toml")
        with pytest.raises(ConfigError) as exc:
            load_policy(bad)
        assert exc.value.key == key and exc.value.line is not None and exc.value.file == str(bad)


# --------------------------------------------------------------------------- README / docs table

def test_readme_links_the_generated_domain_reference_and_carries_no_copy():
    """The domains are documented once, generated: docs/reference/config.rst builds its tables
    from the declaration at build time (``.. windrower-reference:: config``, covered by
    tests/test_docs.py); the README links to it and holds no hand-pasted copy that could go stale."""
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    assert D.MARKER_BEGIN not in readme and D.MARKER_END not in readme, \
        "README.md carries a pasted domains table: the docs' configuration reference is generated instead"
    assert "(docs/reference/config.rst)" in readme
    assert ".. windrower-reference:: config" in (root / "docs" / "reference" / "config.rst").read_text(encoding="utf-8")


def test_domain_table_lists_every_key():
    table = D.domain_table_markdown()
    for key in known_keys():
        assert f"| `{key}` |" in table, key
    assert "NOT DECLARED" not in table


def test_check_size_says_the_limit():
    D.check_size("grid points", 10, D.MAX_GRID_POINTS)
    with pytest.raises(ConfigError) as exc:
        D.check_size("grid points", 5e8, D.MAX_GRID_POINTS, file="--grid", key="current.kpi")
    assert "MAX_GRID_POINTS" in str(exc.value) and f"{D.MAX_GRID_POINTS:,}" in str(exc.value)
    with pytest.raises(ConfigError):
        D.check_size("grid points", float("inf"), D.MAX_GRID_POINTS)


def test_byte_order_mark_and_crlf_are_read(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes("\ufeff[current]\r\nkpi = 12\r\n".encode("utf-8"))
    assert load_config(f).current.kpi == 12.0
    f.write_bytes(b"[current]\nkpi = \xff\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(f)


@pytest.mark.parametrize("item,key", [
    ("current.plant_gain=1000", "current.plant_gain"),            # 1000 * 1.2 leaves (0, 1000]
    ("current.solenoid_pole=1e6", "current.solenoid_pole"),
    ("cylinder.plant.ka3=1e-9", "cylinder.plant.ka3"),           # 1e-9 * 0.5 is below the bound
])
def test_uncertainty_box_lies_in_the_domain(item, key):
    with pytest.raises(ConfigError) as exc:
        load_config(None, [item])
    assert exc.value.key == key and "uncertainty box" in str(exc.value), str(exc.value)
    assert load_config(None, ["cylinder.plant.ka1_rel_uncertainty=0.99"])   # 0.0557 * 0.01 is inside


def test_with_overrides_is_the_tree_of_the_assigned_values(params):
    """with_overrides shares the tables no key enters (speed, issue 24) and is the same tree
    as the nested dict with the values assigned (the definition it replaced)."""
    from windrower_verify.config.loader import Params, canonical_json
    ov = {"current.kpi": 12.0, "cylinder.branch1.kcp": 30.0, "current.filter_num": [0.5, 0.5]}
    q = params.with_overrides(ov)
    data = params.to_dict()
    data["current"]["kpi"], data["cylinder"]["branch1"]["kcp"] = 12.0, 30.0
    data["current"]["filter_num"] = [0.5, 0.5]
    want = Params(data)
    assert canonical_json(q.to_dict()) == canonical_json(want.to_dict()) and repr(q) == repr(want)
    assert q.current.filter_num == (0.5, 0.5) and q.cylinder.branch1._path == "cylinder.branch1"
    assert q.velocity is params.velocity and q.cylinder.branch2 is params.cylinder.branch2
    assert params.current.kpi == 9.4 and params.cylinder.branch1.kcp == 35.1  # the original unchanged
    with pytest.raises(ConfigError, match="current.kpi"):
        params.with_overrides({"current.kpi": "fast"})
