"""Seeded fuzzing of every input: configuration files, --set items, policies, baselines, output paths.

Every outcome is a valid result (a Params tree inside its domains, a baseline the drift
code reads, a written file) or a ConfigError (exit 2) naming the input; never another
exception.  Derandomised (the same examples every run) and bounded by max_examples.
"""

import json
import math
import os
from datetime import timedelta
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from windrower_verify import outputs
from windrower_verify.config import ConfigError, Params, known_keys, load_config, load_policy, parse_override
from windrower_verify.config import domains as D
from windrower_verify.config.shipped import flatten
from windrower_verify.results_schema import parse_baseline, validate_baseline

def FUZZ(n: int) -> settings:
    return settings(max_examples=n, derandomize=True, deadline=timedelta(seconds=5), database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

KEYS = known_keys()
TABLES = sorted({k.rsplit(".", 1)[0] for k in KEYS} | {"curent", "specs", "sim.bogus", "assumptions"})
REPORT = Path(__file__).resolve().parents[1] / "reports" / "results.json"

# values of every TOML kind, with the extremes the fuzzing campaign found
_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                 st.sampled_from([0, -0.0, 1e300, -1e300, 1e-300, 5e-324, 10**400, -(10**400), 2.5, 256]))
_scalar = st.one_of(_num, st.booleans(), st.text(max_size=6))
_value = st.recursive(_scalar, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.sampled_from(["a", "kcp", "zero"]),
                                                                       inner, max_size=2)),
                      max_leaves=8)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)                       # a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"


def _assert_valid(p: Params) -> None:
    flat = flatten(p.to_dict())
    for key, value in flat.items():
        D.check_value(key, value)                  # every value inside its declared domain
    assert not list(D.rule_errors(flat))           # and every rule between keys holds


def _outcome(fn, *args, **kw):
    try:
        return fn(*args, **kw)
    except ConfigError as exc:
        return exc


# --------------------------------------------------------------------------- configuration files

@FUZZ(250)
@given(st.lists(st.tuples(st.sampled_from(KEYS + ["current.kpx", "bogus", "cylinder.branch9.kcp", "specs.x"]),
                          _value), max_size=5),
       st.lists(st.sampled_from(TABLES), max_size=2))
def test_fuzz_toml_files(tmp_path, entries, tables):
    lines = [f"[{t}]" for t in tables] if not entries else []
    lines += [f"{k} = {_toml(v)}" for k, v in entries]
    f = tmp_path / "fuzz.toml"
    f.write_text("\n".join(lines) + "\n", encoding="utf-8")
    for allow in (True, False):
        r = _outcome(load_config, f, allow_specs=allow)
        if isinstance(r, ConfigError):
            assert r.file == str(f), str(r)
        else:
            _assert_valid(r)


@FUZZ(150)
@given(st.text(alphabet=st.characters(codec="utf-8"), max_size=120))
def test_fuzz_raw_text(tmp_path, text):
    f = tmp_path / "raw.toml"
    f.write_text(text, encoding="utf-8", errors="surrogatepass")
    r = _outcome(load_config, f)
    if isinstance(r, ConfigError):
        assert r.file == str(f)
    else:
        _assert_valid(r)


@FUZZ(60)
@given(st.binary(max_size=64), st.sampled_from(["[", "{", "a = [", "a = {b = "]), st.integers(1, 3000))
def test_fuzz_bytes_and_nesting(tmp_path, data, opener, depth):
    f = tmp_path / "bytes.toml"
    f.write_bytes(data + (opener * depth).encode())
    r = _outcome(load_config, f)
    assert isinstance(r, ConfigError) or isinstance(r, Params)


# --------------------------------------------------------------------------- --set and policies

_set_items = st.one_of(
    st.text(max_size=40),
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), st.text(max_size=20)),
    st.builds(lambda k, v: f"{k}={_toml(v)}", st.sampled_from(KEYS), _value),
)


@FUZZ(300)
@given(st.lists(_set_items, min_size=1, max_size=3))
def test_fuzz_set_items(items):
    for item in items:
        r = _outcome(parse_override, item)
        assert isinstance(r, (tuple, ConfigError))
        if isinstance(r, ConfigError):
            assert r.file == "--set"
    r = _outcome(load_config, None, items)
    if isinstance(r, ConfigError):
        assert r.file == "--set", str(r)
    else:
        _assert_valid(r)


@FUZZ(100)
@given(st.lists(st.tuples(st.sampled_from([k for k in KEYS if k.startswith("specs.")] + ["current.kpi", "specs.nope"]),
                          _value), max_size=4))
def test_fuzz_policy_files(tmp_path, entries):
    f = tmp_path / "policy.toml"
    f.write_text("\n".join(f"{k} = {_toml(v)}" for k, v in entries) + "\n", encoding="utf-8")
    r = _outcome(load_policy, f)
    if isinstance(r, ConfigError):
        assert r.file == str(f)
        return
    assert all(k.startswith("specs.") for k in r)
    for k, v in r.items():
        D.check_value(k, v)


# --------------------------------------------------------------------------- baselines

_TEXT = REPORT.read_text(encoding="utf-8")
_json = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20),
                               st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=5)),
                     lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=3), inner,
                                                                                          max_size=3)),
                     max_leaves=6)


def _paths(doc, prefix=()):
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k not in ("config", "assumptions", "versions", "checks", "validation", "robustness", "regions"):
                out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            out += _paths(v, prefix + (i,))
    return out


_PATHS = _paths(json.loads(_TEXT))


_SHIPPED = json.loads(_TEXT)


def _drift_reads(doc):
    """The gate's drift comparison of the shipped document against ``doc`` as the baseline
    (it must run, never raise, on any baseline that validates)."""
    from windrower_verify.gate import drift
    nums = drift.reported_numbers(doc)
    assert nums, "a valid baseline gives drift checks"
    checks = drift.drift_checks(_SHIPPED, doc, None)
    assert len(checks) >= len(nums)
    return nums


@FUZZ(60)   # derandomised: the same 60 examples every run (was 120: 32 CPU-s, the slowest test)
@given(st.sampled_from(_PATHS), st.one_of(_json, st.just("__delete__")))
def test_fuzz_baseline_members(path, replacement):
    doc = json.loads(_TEXT)
    if not path:
        doc = replacement if replacement != "__delete__" else {}
    else:
        node = doc
        for p in path[:-1]:
            node = node[p]
        if replacement == "__delete__":
            del node[path[-1]]
        else:
            node[path[-1]] = replacement
    r = _outcome(validate_baseline, doc, file="base.json")
    if isinstance(r, ConfigError):
        assert r.file == "base.json" and r.key == "--baseline"
    else:
        _drift_reads(r)


@FUZZ(100)
@given(st.one_of(st.text(max_size=60), _json.map(json.dumps),
                 st.integers(1, 6000).map(lambda n: '{"schema_version": ' + "1" * n + "}"),
                 st.integers(1, 3000).map(lambda n: "[" * n + "]" * n)))
def test_fuzz_baseline_text(text):
    r = _outcome(parse_baseline, text, file="base.json")
    if isinstance(r, ConfigError):
        assert r.file == "base.json"
    else:
        _drift_reads(r)


def test_the_committed_report_is_a_valid_baseline():
    doc = parse_baseline(_TEXT, file=str(REPORT))
    assert len(_drift_reads(doc)) > 100


# --------------------------------------------------------------------------- outputs

_names = st.one_of(st.text(max_size=20), st.sampled_from(["", ".", "..", "/", "x.svg", "x.SVG", "sub/x.png",
                                                          "missing/x.svg", "/proc/x.svg", "x" * 300 + ".svg"]))


@FUZZ(150)
@given(_names, st.binary(max_size=64))
def test_fuzz_output_paths(tmp_path, name, data):
    (tmp_path / "sub").mkdir(exist_ok=True)
    target = name if name.startswith("/") else str(tmp_path / name) if name else ""
    r = _outcome(outputs.check_output_path, target, suffixes=(".svg", ".png"), what="--out")
    if isinstance(r, ConfigError):
        assert r.key == "--out"
        return
    w = _outcome(outputs.atomic_write_bytes, r, data)
    if isinstance(w, ConfigError):
        return
    assert Path(r).read_bytes() == data
    assert not [n for n in os.listdir(Path(r).parent) if "wv-tmp" in n]


def test_in_memory_documents_validate_like_files():
    import numpy as np
    doc = json.loads(_TEXT)
    cur = doc["loops"]["current"]
    cur["poles"] = tuple(tuple(np.float64(x) for x in p) for p in cur["poles"])
    cur["stable"] = np.bool_(True)
    assert validate_baseline(doc, file="<results>") is doc
    cur["stable"] = np.float64(1.0)
    with pytest.raises(ConfigError, match="'loops.current.stable': expected true or false"):
        validate_baseline(doc, file="<results>")


@pytest.mark.parametrize("mutate,path", [
    (lambda d: d["loops"].pop("velocity"), "loops.velocity"),
    (lambda d: d["loops"]["velocity"].pop("with_delay"), "loops.velocity.with_delay"),
    (lambda d: d["loops"]["cylinder"]["branches"]["3"]["margins"].update(gain_margin="6"),
     "loops.cylinder.branches.3.margins.gain_margin"),
    (lambda d: d["loops"]["current"].update(poles=[[1.0]]), "loops.current.poles[0]"),
    (lambda d: d["loops"]["current"].update(dt=0), "loops.current.dt"),
    (lambda d: d["lmi"].update(status="solved"), "lmi.status"),
    (lambda d: d["claims"].append(3), "claims[28]"),
    (lambda d: d["loops"]["current"].update(spectral_radius=10 ** 400), "loops.current.spectral_radius"),
])
def test_wrong_members_are_named_by_json_path(mutate, path):
    doc = json.loads(_TEXT)
    mutate(doc)
    with pytest.raises(ConfigError) as exc:
        validate_baseline(doc, file="b.json")
    assert f"'{path}'" in str(exc.value) and exc.value.file == "b.json" and exc.value.key == "--baseline", str(exc.value)


def test_an_empty_loops_object_does_not_switch_drift_off():
    with pytest.raises(ConfigError, match="'loops.current' is missing"):
        validate_baseline({"schema_version": 1, "loops": {}}, file="b.json")


# --------------------------------------------------------------------------- the gate in-process

_LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=False, allow_infinity=False, width=32), st.text(max_size=5),
                    st.lists(st.none(), max_size=2), st.just([]), st.just({}))


def _paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k in ("figure_data", "robustness", "config", "assumptions", "claims"):
                continue
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


@pytest.fixture(scope="module")
def gate_document(shipped_results):
    """The shipped document without the sections the gate does not read (and the fuzzer does
    not mutate): cheap to copy per example."""
    return {k: v for k, v in shipped_results.items() if k not in ("figure_data", "robustness")}


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_gate_over_mutated_documents(gate_document, params, data):
    """The gate over a results document with members replaced by wrong types or values:
    never an exception, an exit code 0 or 1, and 0 only when every gated check passes."""
    import copy
    from windrower_verify import gate as G
    doc = copy.deepcopy(gate_document)
    paths = sorted(_paths(doc), key=str)
    for path in data.draw(st.lists(st.sampled_from(paths), min_size=1, max_size=4)):
        node = doc
        try:
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = data.draw(_LEAVES)
        except (KeyError, IndexError, TypeError):
            continue
    res = G.run_gate(params, results=doc)
    assert res.exit_code in (0, 1)
    gated = [c for c in res.checks if c.status not in ("info", "waived")]   # waived: a deviation the policy accepts
    assert (res.exit_code == 0) == (bool(gated) and all(c.status == "pass" for c in gated))
