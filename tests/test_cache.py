"""The step cache (windrower_verify.cache): a cached result is the fresh one, byte for byte;
a step is recomputed exactly when a key it read, the code or the environment changes."""

import json

import pytest

from windrower_verify import cache as cache_mod
from windrower_verify.cache import StepCache, TracedParams, Tracer
from windrower_verify.config import default_params, load_config
from windrower_verify.environment import RUN_KEYS
from windrower_verify.results import build_results, dumps


def _doc_bytes(doc):
    """The document's bytes less the run's own keys (the commit may move during a session)."""
    return dumps({**doc, "versions": {k: v for k, v in doc["versions"].items() if k not in RUN_KEYS}})


def test_tracing_records_what_a_step_reads(params):
    t = Tracer()
    tp = TracedParams(params, t)
    assert tp.current.kpi == params.current.kpi
    _ = tp["cylinder"]["branch1"].kcp
    assert set(t.reads) == {"current.kpi", "cylinder.branch1.kcp"}
    t2 = Tracer()
    TracedParams(params, t2).velocity.to_dict()  # a section read whole
    assert "velocity.kp" in t2.reads and all(k.startswith("velocity.") for k in t2.reads)


def test_a_derived_tree_records_the_keys_it_was_derived_from(params):
    t = Tracer()
    tp = TracedParams(params, t)
    q = tp.with_overrides({"current.kpi": 2.0 * tp.current.kpi})
    assert q.current.kpi == 2.0 * params.current.kpi
    assert q.current.zero == params.current.zero
    # the overridden key itself is not a dependency (its value came from current.kpi, read),
    # the unchanged one read through the derived tree is
    assert "current.zero" in t.reads and t.reads["current.kpi"] == json.dumps(params.current.kpi)


def _square_gain(p, factor):
    return {"value": p.current.kpi * factor}


def test_hits_misses_and_invalidation(tmp_path, params):
    c = StepCache(tmp_path)
    assert c.run("s", params, _square_gain, 2.0) == {"value": params.current.kpi * 2.0}
    assert c.run("s", params, _square_gain, 2.0) == {"value": params.current.kpi * 2.0}
    assert c.stats.misses == ["s"] and c.stats.hits == ["s"]
    # a key the step did not read: still a hit
    assert c.run("s", params.with_overrides({"velocity.kp": 0.2}), _square_gain, 2.0)
    assert c.stats.hits == ["s", "s"]
    # a key it read, another argument: recomputed
    c.run("s", params.with_overrides({"current.kpi": 12.0}), _square_gain, 2.0)
    c.run("s", params, _square_gain, 3.0)
    assert c.stats.misses == ["s", "s", "s"]
    # another code version or environment: recomputed (the same directory, the same call)
    other_code = StepCache(tmp_path, code="another code version")
    other_code.run("s", params, _square_gain, 2.0)
    other_env = StepCache(tmp_path, code="another code version", environment="another environment")
    other_env.run("s", params, _square_gain, 2.0)
    assert other_code.stats.misses == ["s"] and other_env.stats.misses == ["s"]
    assert other_code.run("s", params, _square_gain, 2.0) and other_code.stats.hits == ["s"]
    # the defaults are the package's own: a new cache on the directory hits
    again = StepCache(tmp_path)
    again.run("s", params, _square_gain, 2.0)
    assert again.stats.hits == ["s"] and again.stats.misses == []


def test_an_unreadable_entry_is_a_miss(tmp_path, params):
    c = StepCache(tmp_path)
    c.run("s", params, _square_gain, 2.0)
    for f in tmp_path.rglob("value-*.pickle"):
        f.write_bytes(b"not a pickle")
    assert c.run("s", params, _square_gain, 2.0) == {"value": params.current.kpi * 2.0}
    assert c.stats.misses == ["s", "s"]


def test_arguments_must_be_data(tmp_path, params):
    with pytest.raises(TypeError, match="must be data"):
        StepCache(tmp_path).run("s", params, lambda p, f: 0, object())


@pytest.fixture(scope="module")
def gate_documents(tmp_path_factory, retuned_gate_document):
    """The gate's document of the shipped design computed fresh (with a cold cache) and
    again (warm), and of a one-key retune computed warm and fresh."""
    d = tmp_path_factory.mktemp("cache")
    base, retuned = default_params(), load_config(None, ("current.kpi=12",))
    cold = StepCache(d)
    docs = {"cold": _doc_bytes(build_results(base, scope="gate", cache=cold))}
    warm = StepCache(d)
    docs["warm"] = _doc_bytes(build_results(base, scope="gate", cache=warm))
    one = StepCache(d)
    docs["one_key_warm"] = _doc_bytes(build_results(retuned, scope="gate", cache=one))
    docs["one_key_fresh"] = _doc_bytes(retuned_gate_document)
    return docs, cold.stats, warm.stats, one.stats


def test_cached_documents_are_byte_identical(gate_documents):
    docs, cold, warm, one = gate_documents
    assert not cold.hits and len(cold.misses) >= 13  # every step: the ten gated loops, LMI, validation, cascade
    assert docs["warm"] == docs["cold"] and sorted(warm.hits) == sorted(cold.misses) and not warm.misses
    assert docs["one_key_warm"] == docs["one_key_fresh"]


def test_a_one_key_change_recomputes_only_the_steps_it_reaches(gate_documents):
    _, cold, _, one = gate_documents
    # current.kpi enters the current loops and the cascade runs, not the cylinder or velocity
    # loops (their models take the current loop as ideal) nor the switched-system LMI
    assert "loop:current" in one.misses and "loop:current.with_filter" in one.misses
    assert "validation" in one.misses
    assert not any(s.startswith(("loop:cylinder", "loop:velocity")) for s in one.misses)
    assert "stability_sections" in one.hits


def test_a_memo_charges_a_step_with_the_reads_of_the_value_it_takes(params):
    """A run shared through a memo (validation.runs_for, analysis.cascade) charges every step
    that takes it with the keys it was computed from (else a step cached on fewer keys)."""
    from windrower_verify.cache import memo
    store, t1, t2 = {}, Tracer(), Tracer()
    p1, p2 = TracedParams(params, t1), TracedParams(params, t2)
    v = memo(store, "k", p1, lambda: p1.current.kpi * 2.0, 4)
    assert memo(store, "k", p2, lambda: pytest.fail("computed again"), 4) == v
    assert t2.reads == t1.reads == {"current.kpi": json.dumps(params.current.kpi)}
    # a key the computing view masked (derived from its own reads) is charged to a view
    # that does not mask it, at its value there
    retuned = params.with_overrides({"current.kpi": 5.0})
    store, t3, t4 = {}, Tracer(), Tracer()
    p3 = TracedParams(params, t3).with_overrides({"current.kpi": 5.0})
    memo(store, "k", p3, lambda: p3.current.kpi + p3.current.zero, 4)
    assert "current.kpi" not in t3.reads and "current.zero" in t3.reads
    memo(store, "k", TracedParams(retuned, t4), lambda: pytest.fail("computed again"), 4)
    assert t4.reads["current.kpi"] == "5.0" and "current.zero" in t4.reads
    # a value computed untraced: the step taking it depends on the whole tree
    store, t5 = {}, Tracer()
    memo(store, "k", params, lambda: 1, 4)
    memo(store, "k", TracedParams(params, t5), lambda: 2, 4)
    assert len(t5.reads) == len(list(cache_mod._leaves(params, "")))
    # the size bound
    store = {}
    for i in range(6):
        memo(store, i, params, lambda: i, 4)
    assert sorted(store) == [2, 3, 4, 5]


def test_shared_runs_do_not_make_a_step_depend_on_the_whole_tree(params):
    """validation.runs_for keys its runs by the configuration without reading it through the
    step's view: a step depends on the keys its runs read, not on every key (issue 24: a
    one-key change recomputed the validation and cascade steps whatever the key)."""
    from windrower_verify import validation
    t1, t2 = Tracer(), Tracer()
    r1 = validation.runs_for(TracedParams(params, t1))
    assert r1.get("test-probe", lambda: r1.params.current.kpi) == params.current.kpi
    assert set(t1.reads) == {"current.kpi"}
    r2 = validation.runs_for(TracedParams(params, t2))   # the same configuration: the run is shared
    assert r2.get("test-probe", lambda: pytest.fail("run again")) == params.current.kpi
    assert set(t2.reads) == {"current.kpi"}


def test_a_section_record_survives_the_cache(tmp_path, params):
    """The valve regions' records (a MappingProxyType inside) are kept like any step: the
    full-scope stability step was computed again on every configuration of the sensitivity
    study because its value could not be pickled (issue 24)."""
    from windrower_verify.analysis.regions import RegionResult
    r = RegionResult.of({"verdict": "stable", "argument": "Jury test", "poles": [0.5, 0.25]})
    c = StepCache(tmp_path)
    c.run("regions", params, lambda p: {"1A": r})
    back = StepCache(tmp_path)
    got = back.run("regions", params, lambda p: pytest.fail("computed again"))["1A"]
    assert got == r and got["poles"] == [0.5, 0.25] and back.stats.hits == ["regions"]
    assert not c.stats.unstored
    c.run("unpicklable", params, lambda p: (lambda: 0))   # a value that cannot be kept is reported
    assert c.stats.unstored == ["unpicklable"]
