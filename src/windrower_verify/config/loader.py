"""Load, merge and validate the configuration into one frozen parameter tree.

The paper's design ships as ``paper.toml`` beside this module.  A user's TOML file
may be partial: it is merged over the shipped design, then ``--set KEY=VALUE``
overrides are applied, then every value is validated.  The result is a
:class:`Params` tree (immutable, hashable, attribute access) passed explicitly to
every analysis; no module keeps a mutable default.

Errors raise :class:`ConfigError`, whose message names the file, the line where it
is known, the key, what was expected and what was found.  The CLI turns it into
exit code 2.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import re
import tomllib
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from .errors import ConfigError, read_input_text


class _DomainsModule:
    """The domain declaration, imported on first use (so that ``python -m
    windrower_verify.config.domains`` runs the module without a second copy)."""

    def __getattr__(self, name: str):
        from . import domains
        return getattr(domains, name)


D = _DomainsModule()

from .shipped import ASSUMPTIONS_TABLE, PAPER_FILE, flatten, paper_defaults, paper_document, shipped_flat  # noqa: F401


class Params(Mapping[str, Any]):
    """An immutable nested parameter section with attribute access.

    ``params.cylinder.branch1.kcp``, ``params["current"]["kpi"]`` and
    ``params.get_path("velocity.kp")`` all work.  Lists are stored as tuples.
    """

    __slots__ = ("_data", "_path")

    def __init__(self, data: Mapping[str, Any], path: str = ""):
        frozen = {}
        for k, v in data.items():
            frozen[k] = _frozen(v, f"{path}.{k}" if path else k)
        object.__setattr__(self, "_data", frozen)
        object.__setattr__(self, "_path", path)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._data[name]
        except KeyError:
            raise AttributeError(f"no parameter '{self._path + '.' if self._path else ''}{name}'") from None

    def __setattr__(self, name, value):  # pragma: no cover - immutability guard
        raise AttributeError("Params is immutable; use with_overrides()")

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(canonical_json(self.to_dict()))

    def __eq__(self, other) -> bool:
        return isinstance(other, Params) and self.to_dict() == other.to_dict()

    def __repr__(self) -> str:
        return f"Params({self.to_dict()!r})"

    def get_path(self, dotted: str) -> Any:
        node: Any = self
        for part in dotted.split("."):
            node = node[part]
        return node

    def to_dict(self) -> dict:
        out = {}
        for k, v in self._data.items():
            if isinstance(v, Params):
                out[k] = v.to_dict()
            elif isinstance(v, tuple):
                out[k] = list(v)
            else:
                out[k] = v
        return out

    def with_overrides(self, overrides: Mapping[str, Any], *, check_domain: bool = True) -> "Params":
        """A new tree with dotted keys replaced (used by sweeps, inferences and tests).

        Keys, types and each key's own domain are always checked; ``check_domain=False``
        skips the rules between keys, for analyses that scan one loop's parameter beyond what the whole
        cascade's configuration would accept (e.g. the velocity sample time alone).
        """
        flat = _defaults_flat_shared()
        origins = {}
        checked = {}
        for dotted, value in overrides.items():
            checked[dotted] = _check_known(dotted, value, flat, source="<override>", line=None)
            origins[dotted] = ("<override>", None, 0)
        new = _replaced(self, checked)
        if new is None:  # a section, or a key the tree lacks: rebuilt from its data
            data = self.to_dict()
            for dotted, value in checked.items():
                _assign(data, dotted, value)
            new = Params(data)
        if check_domain:
            _check_rules(new._flat_data(), origins, source="<override>")
        return new

    def _flat_data(self) -> dict[str, Any]:
        """``flatten(self.to_dict())`` without building the nested dict."""
        out: dict[str, Any] = {}

        def walk(node: Params, prefix: str) -> None:
            for k, v in node._data.items():
                key = f"{prefix}.{k}" if prefix else k
                if isinstance(v, Params):
                    walk(v, key)
                else:
                    out[key] = list(v) if isinstance(v, tuple) else v
        walk(self, "")
        return out


_LEAF_TYPES = frozenset({float, int, str, bool, type(None)})


def _frozen(v: Any, path: str) -> Any:
    """A value as a :class:`Params` tree stores it: tables as Params (one already at this
    path kept: it is immutable), lists as tuples."""
    t = type(v)
    if t in _LEAF_TYPES:
        return v
    if t is Params and v._path == path:
        return v
    if isinstance(v, Mapping):
        return Params(v, path)
    if isinstance(v, list):
        return tuple(v)
    return v


def _replaced(tree: Params, values: Mapping[str, Any]) -> Params | None:
    """A root tree with the dotted keys given new values, sharing every table no key enters
    (the same tree as ``Params`` of the nested dict with the values assigned); None when a
    key's table is missing or ``tree`` is not a root."""
    if tree._path != "":
        return None
    root: dict = dict(tree._data)
    copied: dict[str, dict] = {"": root}   # tables already copied, by path
    for dotted, value in values.items():
        parts = dotted.split(".")
        node, path = root, ""
        for part in parts[:-1]:
            path = f"{path}.{part}" if path else part
            if path not in copied:
                child = node.get(part)
                if type(child) is not Params:
                    return None
                copied[path] = dict(child._data)
            node[part] = copied[path]
            node = copied[path]
        node[parts[-1]] = _frozen(list(value) if isinstance(value, tuple) else value, dotted)
    return _rebuilt(root, "", copied)


def _rebuilt(data: dict, path: str, copied: Mapping[str, dict]) -> Params:
    out = {}
    for k, v in data.items():
        sub = f"{path}.{k}" if path else k
        out[k] = _rebuilt(v, sub, copied) if sub in copied and v is copied[sub] else v
    p = object.__new__(Params)
    object.__setattr__(p, "_data", out)
    object.__setattr__(p, "_path", path)
    return p


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


# --------------------------------------------------------------------------- defaults

@lru_cache(maxsize=1)
def _defaults_flat_shared() -> Mapping[str, Any]:
    """:func:`shipped_flat` computed once, read-only (the override checks read it)."""
    from types import MappingProxyType
    return MappingProxyType(shipped_flat())


def known_keys() -> list[str]:
    """Every configuration key by its dotted name, sorted."""
    return sorted(shipped_flat())


def assumptions() -> dict[str, str]:
    """Every value the paper does not print: dotted key -> one line of reasoning."""
    table = paper_document().get(ASSUMPTIONS_TABLE, {})
    keys = set(shipped_flat())
    missing = sorted(k for k in table if k not in keys)
    if missing:  # a packaging defect, caught by the tests
        raise RuntimeError(f"assumptions table names unknown keys: {missing}")
    return dict(sorted(table.items()))


# --------------------------------------------------------------------------- line map

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\[\]]+?)\s*\]\]?\s*(#.*)?$")
_ASSIGN = re.compile(r"^\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=")


def _clean_key(raw: str) -> str:
    return raw.replace('"', "").replace("'", "").replace(" ", "").replace("\t", "")


def key_occurrences(text: str) -> list[tuple[str, int, bool]]:
    """(dotted key or table name, 1-based line, is a table header) in file order."""
    out: list[tuple[str, int, bool]] = []
    table = ""
    for n, raw in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(raw)
        if m:
            table = _clean_key(m.group(2))
            if m.group(1) == "[":
                out.append((table, n, True))
            continue
        m = _ASSIGN.match(raw)
        if m:
            key = _clean_key(m.group(1))
            out.append((f"{table}.{key}" if table else key, n, False))
    return out


def key_lines(text: str) -> dict[str, int]:
    """Map dotted keys (and table names) to the 1-based line where they are set."""
    lines: dict[str, int] = {}
    for key, n, _ in key_occurrences(text):
        lines.setdefault(key, n)
    return lines


def _line_of(lines: Mapping[str, int | None], dotted: str) -> int | None:
    """The key's line; for a table set only through dotted keys the first line that sets
    one of its keys; else that of the nearest enclosing key or table (an inline table)."""
    if lines.get(dotted) is not None:
        return lines[dotted]
    under = [n for k, n in lines.items() if n is not None and k.startswith(dotted + ".")]
    if under:
        return min(under)
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        n = lines.get(".".join(parts[:i]))
        if n is not None:
            return n
    return None


def _duplicate(text: str) -> tuple[str, int, int] | None:
    """(key, first line, second line) of the first key or table set twice or overwritten."""
    seen: dict[str, tuple[int, bool]] = {}
    prefixes: dict[str, int] = {}            # proper prefixes of the keys seen -> first line
    for key, n, header in key_occurrences(text):
        if key in seen:
            return key, seen[key][0], n
        parts = key.split(".")
        for i in range(1, len(parts)):
            p = ".".join(parts[:i])
            if p in seen and not seen[p][1]:
                return p, seen[p][0], n
        if not header and key in prefixes:
            return key, prefixes[key], n
        seen[key] = (n, header)
        for i in range(1, len(parts)):
            prefixes.setdefault(".".join(parts[:i]), n)
    return None


# --------------------------------------------------------------------------- checking

def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        return "list of numbers"
    if isinstance(v, Mapping):
        return "table"
    return type(v).__name__


def did_you_mean(key: str, candidates) -> str:
    """' (did you mean 'x'?)' for the closest candidate key, or ''."""
    return _suggest(key, candidates)


def _suggest(key: str, candidates) -> str:
    """The closest spelling, and the key whose last part holds every word of ``key``'s last
    part sharing most words with ``key`` (``sim.terrain.scale`` ->
    ``montecarlo.run.terrain_scale``): at most two suggestions."""
    import re
    if len(key) > 200:                  # no configuration key is this long: nothing to suggest
        return ""
    candidates = list(candidates)
    close = difflib.get_close_matches(key, candidates, n=1, cutoff=0.6)
    words = set(re.split(r"[._]", key))
    leaf_words = set(key.rsplit(".", 1)[-1].split("_"))
    by_words = sorted((c for c in candidates if leaf_words <= set(c.rsplit(".", 1)[-1].split("_"))),
                      key=lambda c: (-len(words & set(re.split(r"[._]", c))), c))
    close += [c for c in by_words[:1] if c not in close]
    if not close:
        return ""
    return " (did you mean " + " or ".join(f"'{c}'" for c in close) + "?)"


def _tables(flat: Mapping[str, Any]) -> set[str]:
    out = set()
    for k in flat:
        parts = k.split(".")
        for i in range(1, len(parts)):
            out.add(".".join(parts[:i]))
    return out


def _check_known(key: str, value: Any, flat: Mapping[str, Any], *, source: str, line: int | None) -> Any:
    """The value normalised to the key's domain, or ConfigError naming source, line and key."""
    if key not in flat:
        tables = _tables(flat)
        if key in tables:
            example = next(k for k in sorted(flat) if k.startswith(key + ".")).rsplit(".", 1)[1]
            raise ConfigError(f"is a table of the configuration, expected its keys, e.g. '{key}.{example}'",
                              file=source, line=line, key=key)
        raise ConfigError("unknown key" + _suggest(key, flat), file=source, line=line, key=key)
    domain = D.DOMAINS.get(key)
    if domain is not None:
        try:
            return D.check_value(key, value, domain)
        except ValueError as exc:
            raise ConfigError(str(exc), file=source, line=line, key=key) from None
    return _check_undeclared(key, value, flat, source=source, line=line)


def _check_undeclared(key: str, value: Any, flat: Mapping[str, Any], *, source: str, line: int | None) -> Any:
    """A key without a declared domain (a packaging defect the tests catch): its type only."""
    expected, found = _type_name(flat[key]), _type_name(value)
    if expected != found:
        raise ConfigError(f"expected a {expected}, found a {found}", file=source, line=line, key=key)
    if found == "number":
        try:
            ok = math.isfinite(float(value))
        except OverflowError:
            ok = False
        if not ok:
            raise ConfigError("expected a finite number", file=source, line=line, key=key)
        return float(value) if isinstance(value, int) else value
    return value


def _assign(data: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = list(value) if isinstance(value, tuple) else value


_ORDER = {"file": 0, "--set": 1, "policy": 2}


def _where(origin: tuple) -> str:
    src, line, _ = origin
    return src if line is None else f"{src}:{line}"


def _check_rules(flat: Mapping[str, Any], origins: Mapping[str, tuple], *, source: str) -> None:
    """Raise ConfigError for the first rule between keys the configuration breaks.

    The error names the key the user set (the latest-applied source first: a policy,
    then ``--set``, then the file; within one source the rule's own order), with its
    file and line, and gives the other keys' values and where they come from.
    """
    for rule, msg in D.rule_errors(flat):
        set_keys = [k for k in rule.keys if k in origins]
        if set_keys:
            top = max(origins[k][2] for k in set_keys)
            blame = next(k for k in set_keys if origins[k][2] == top)
            src, line, _ = origins[blame]
        else:
            blame, src, line = rule.keys[0], source, None
        others = [f"{k} = {_short(flat[k])} ({_where(origins[k]) if k in origins else 'shipped'})"
                  for k in rule.keys if k != blame]
        raise ConfigError(msg + (f"; with {', '.join(others)}" if others else ""), file=src, line=line, key=blame)


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def validate(data: Mapping[str, Any], *, source: str, lines: Mapping[str, int]) -> None:
    """Check every declared key's own domain, then the rules between keys.

    ``data`` is a nested configuration (possibly without some tables, e.g. ``sim``; rules
    over absent keys are skipped).  Errors name ``source`` and the line from ``lines``.
    """
    flat = flatten(data)
    for key, value in flat.items():
        d = D.DOMAINS.get(key)
        if d is not None:
            try:
                D.check_value(key, value, d)
            except ValueError as exc:
                raise ConfigError(str(exc), file=source, line=_line_of(lines, key), key=key) from None
    origins = {k: (source, n, 0) for k, n in lines.items() if k in flat}
    _check_rules(flat, origins, source=source)


# --------------------------------------------------------------------------- overrides

_DOTTED = re.compile(r"^[A-Za-z0-9_\-]+(\.[A-Za-z0-9_\-]+)*$")
_BARE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``KEY=VALUE`` with a TOML value (a bare word is taken as a string).

    The key is a dotted name; the value one TOML value on one line (a newline or other
    control character is an error, never silently cut off).
    """
    if not isinstance(text, str):
        raise ConfigError(f"expected KEY=VALUE text, found {type(text).__name__}", file="--set")
    shown = text if len(text) <= 80 else text[:77] + "..."
    if len(text) > D.MAX_OVERRIDE_CHARS:
        raise ConfigError(f"expected at most {D.MAX_OVERRIDE_CHARS} characters (MAX_OVERRIDE_CHARS), "
                          f"found {len(text)}", file="--set")
    bad = next((c for c in text if ord(c) < 32 or ord(c) == 127), None)
    if bad is not None:
        raise ConfigError(f"expected KEY=VALUE on one line, found the control character {bad!r} in {shown!r}",
                          file="--set")
    if "=" not in text:
        raise ConfigError(f"expected KEY=VALUE, found {shown!r}", file="--set")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ConfigError(f"expected KEY=VALUE with a dotted key, found {shown!r}", file="--set")
    if not _DOTTED.match(key):
        raise ConfigError(f"expected a dotted key of letters, digits and '_' (e.g. current.kpi), found {key!r}",
                          file="--set")
    if not raw:
        raise ConfigError("expected a value after '=', found nothing", file="--set", key=key)
    try:
        doc = tomllib.loads(f"v = {raw}")
    except tomllib.TOMLDecodeError:
        if raw.lower() in ("nan", "+nan", "-nan", "inf", "+inf", "-inf"):
            return key, float(raw)
        if _BARE.match(raw) and raw.lower() not in ("true", "false"):
            return key, raw
        raise ConfigError(f"expected a TOML value (number, true/false, \"string\", [list]), found {raw[:60]!r}",
                          file="--set", key=key) from None
    except RecursionError:
        raise ConfigError("expected a TOML value, found one nested too deeply", file="--set", key=key) from None
    except ValueError as exc:  # e.g. an integer beyond Python's digit limit
        raise ConfigError(f"expected a TOML value, found one that cannot be read ({_first_words(exc)})",
                          file="--set", key=key) from None
    if set(doc) != {"v"}:
        raise ConfigError(f"expected one value, found more text in {raw[:60]!r}", file="--set", key=key)
    return key, doc["v"]


def _first_words(exc: BaseException) -> str:
    text = str(exc).split(";")[0]
    return text if len(text) <= 100 else text[:97] + "..."


# --------------------------------------------------------------------------- loading

SPECS_TABLE = "specs"
WAIVER_TABLE = "waiver"
_WAIVER_REFUSED = ("a waiver ([[waiver]]: check, limit, reason) is read only from the policy file (gate --policy "
                   "FILE, default the shipped policy), never from the file under test or --set")
_SPECS_REFUSED = ("the gate's thresholds (specs.*) are not read from the file under test or --set; "
                  "pass them with --policy FILE")


def _threshold_refused(dotted: str) -> str | None:
    """Why the gate refuses ``dotted`` from the file under test (a key, or a table holding
    threshold inputs only) or None."""
    if dotted in D.THRESHOLD_INPUTS:
        return (f"is a threshold input of the gate (it moves the limit of {D.THRESHOLD_INPUTS[dotted]}); the "
                "file under test and --set may not change it: pass it with --policy FILE")
    return None


def _parse_toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        dup = _duplicate(text)
        msg = str(exc)
        if dup is not None and ("overwrite" in msg or "declare" in msg):
            key, first, again = dup
            raise ConfigError(f"set twice (first at line {first}); a key or table may appear once",
                              file=source, line=again, key=key) from None
        m = re.search(r"line (\d+)", msg)
        raise ConfigError(f"malformed TOML: {msg}", file=source, line=int(m.group(1)) if m else None) from None
    except RecursionError:
        raise ConfigError("malformed TOML: arrays or inline tables nested too deeply", file=source) from None
    except ValueError as exc:  # an integer beyond Python's digit limit
        line = next((n for n, raw in enumerate(text.splitlines(), 1) if re.search(r"\d{4000,}", raw)), None)
        raise ConfigError(f"a value cannot be read ({_first_words(exc)})", file=source, line=line) from None


def _read_toml(path: str | Path, what: str) -> tuple[dict, dict[str, int], str]:
    source = str(path)
    text = read_input_text(path, what=what, max_bytes=D.MAX_CONFIG_BYTES)
    user = _parse_toml(text, source)
    return user, key_lines(text), source


def _walk_user(user: Mapping[str, Any], flat: Mapping[str, Any], *, source: str, lines: Mapping[str, int],
               refuse: Callable[[str], str | None]) -> list[tuple[str, Any, int | None]]:
    """[(dotted key, normalised value, line)] of a user's document.

    Every table must be a table of the configuration (an empty unknown section is an
    error too) and every value a known key inside its domain.  ``refuse(dotted)`` gives a
    reason a key or table may not be set here (or None).  Of several errors the one on
    the earliest line is raised.
    """
    tables = _tables(flat)
    out = []
    # (line, make the error): messages are made for the one error raised only, so that a
    # file of thousands of unknown keys costs one suggestion search, not thousands
    errors: list[tuple[int | None, Callable[[], ConfigError]]] = []
    stack = [("", user)]
    while stack:
        prefix, node = stack.pop()
        for k, v in node.items():
            dotted = f"{prefix}.{k}" if prefix else k
            line = _line_of(lines, dotted)

            def fail(msg, line=line, dotted=dotted) -> None:
                errors.append((line, lambda: ConfigError(msg() if callable(msg) else msg, file=source, line=line,
                                                         key=dotted)))
            why = refuse(dotted)
            if why:
                fail(why)
            elif "." in k or not k.strip():
                fail(f"the quoted key {k!r} is not a configuration key: write a dotted key unquoted "
                     "(e.g. current.kpi = 9.4) or a [table]")
            elif isinstance(v, Mapping):
                if dotted in tables:
                    stack.append((dotted, v))
                elif dotted in flat:
                    kind = D.type_name(D.DOMAINS[dotted]) if dotted in D.DOMAINS else _type_name(flat[dotted])
                    fail(f"is a single value of the configuration ({kind}), found a table")
                else:
                    fail(lambda dotted=dotted: "unknown table" + _suggest(dotted, sorted(tables) or flat))
            elif dotted in tables:
                fail(f"is a table of the configuration, found a single value ({_short(v)})")
            elif dotted not in flat:
                fail(lambda dotted=dotted: "unknown key" + _suggest(dotted, flat))
            else:
                try:
                    out.append((dotted, _check_known(dotted, v, flat, source=source, line=line), line))
                except ConfigError as exc:
                    errors.append((exc.line, lambda exc=exc: exc))
    if errors:
        raise min(errors, key=lambda e: (e[0] is None, e[0] or 0))[1]()
    out.sort(key=lambda e: (e[2] is None, e[2] or 0))
    return out


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (), *,
                allow_specs: bool = True, policy: str | Path | None = None) -> Params:
    """The paper's design, a user's file merged over it, ``KEY=VALUE`` overrides, a policy.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file (partial files allowed).  It must be a regular file; a FIFO, a
        directory or a device is an error, never a wait.
    overrides : sequence of str
        ``KEY=VALUE`` items (``--set``), applied after the file.
    allow_specs : bool
        ``False`` (the gate) refuses any ``specs.*`` key and every threshold input
        (:data:`~windrower_verify.config.domains.THRESHOLD_INPUTS`) in the file or the
        overrides: the file under test may not relax the thresholds it is checked against.
    policy : str or Path, optional
        A policy file (:func:`load_policy`): its ``specs.*`` values are applied last.

    Raises
    ------
    ConfigError
        Naming the file (or ``--set``), the line and the key of the first value outside
        its domain, and for a rule between keys the key the user set.
    """
    data = paper_defaults()
    flat = flatten(data)
    origins: dict[str, tuple] = {}
    source = "<paper defaults>"

    def refuse_specs(dotted: str) -> str | None:
        if dotted == WAIVER_TABLE or dotted.startswith(WAIVER_TABLE + ".") or dotted.startswith(WAIVER_TABLE + "["):
            return _WAIVER_REFUSED
        if not allow_specs and (dotted == SPECS_TABLE or dotted.startswith(SPECS_TABLE + ".")):
            return _SPECS_REFUSED
        if not allow_specs and _threshold_refused(dotted):
            return _threshold_refused(dotted)
        if dotted == ASSUMPTIONS_TABLE:
            return "the assumptions table belongs to the shipped design; a user file sets values only"
        return None

    if path is not None:
        user, lines, source = _read_toml(path, "configuration")
        try:
            entries = _walk_user(user, flat, source=source, lines=lines, refuse=refuse_specs)
        except RecursionError:
            raise ConfigError("tables nested too deeply", file=source) from None
        for key, value, line in entries:
            _assign(data, key, value)
            origins[key] = (source, line, _ORDER["file"])
    for item in overrides:
        key, value = parse_override(item)
        why = refuse_specs(key)
        if why:
            raise ConfigError(why, file="--set", key=key)
        value = _check_known(key, value, flat, source="--set", line=None)
        _assign(data, key, value)
        origins[key] = ("--set", None, _ORDER["--set"])
    if policy is not None:
        psrc = str(policy)
        values, plines = _load_policy_entries(policy)
        for key, value in values.items():
            _assign(data, key, value)
            origins[key] = (psrc, plines.get(key), _ORDER["policy"])
    _check_rules(flatten(data), origins, source=source)
    return Params(data)


def load_policy_document(path: str | Path) -> tuple[dict, str, str]:
    """(parsed TOML, text, source) of a policy file, read as every input is."""
    source = str(path)
    text = read_input_text(path, what="policy", max_bytes=D.MAX_CONFIG_BYTES)
    return _parse_toml(text, source), text, source


def _load_policy_entries(path: str | Path) -> tuple[dict[str, Any], dict[str, int | None]]:
    flat = shipped_flat()
    user, lines, source = _read_toml(path, "policy")
    # [[waiver]] entries belong to the gate (windrower_verify.gate.waivers), checked there
    user = {k: v for k, v in user.items() if k != WAIVER_TABLE}

    def only_specs(dotted: str) -> str | None:
        top = dotted.split(".", 1)[0]
        if top == SPECS_TABLE or dotted in D.THRESHOLD_INPUTS:
            return None
        if any(k.startswith(dotted + ".") for k in D.THRESHOLD_INPUTS):
            return None                    # a table on the way to a threshold input
        return (f"a policy file sets only the gate's thresholds (the [{SPECS_TABLE}] table and the threshold "
                f"inputs {', '.join(sorted(D.THRESHOLD_INPUTS))}), found '{dotted}'")
    try:
        entries = _walk_user(user, flat, source=source, lines=lines, refuse=only_specs)
    except RecursionError:
        raise ConfigError("tables nested too deeply", file=source) from None
    return {k: v for k, v, _ in entries}, {k: n for k, _, n in entries}


def load_policy(path: str | Path) -> dict[str, Any]:
    """The gate's thresholds from a policy file: ``{"specs.x": value}``, each in its domain.

    A policy file may set only ``specs.*`` keys (a ``[specs]`` table) and the threshold
    inputs (:data:`~windrower_verify.config.domains.THRESHOLD_INPUTS`); anything else, an
    unknown key or a value outside its domain is a :class:`ConfigError` naming the file,
    line and key.
    """
    return _load_policy_entries(path)[0]


def differences_from_shipped(config: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """(key, shipped value, value) of every key whose value in the resolved configuration
    ``config`` (a results document's ``config``) differs from the shipped design's, sorted by
    key; a key the shipped design lacks has shipped value ``None``.  Empty for the shipped design."""
    def norm(v):
        return [norm(x) for x in v] if isinstance(v, (list, tuple)) else v
    shipped = flatten(default_params().to_dict())
    given = flatten(config) if isinstance(config, Mapping) else {}
    return [(k, shipped.get(k), given.get(k)) for k in sorted(set(shipped) | set(given))
            if norm(shipped.get(k)) != norm(given.get(k))]


def default_params() -> Params:
    """The shipped design (a fresh tree each call; cheap enough)."""
    return load_config(None)


def config_hash(params: Params) -> str:
    """SHA-256 of the resolved configuration's canonical JSON."""
    return hashlib.sha256(canonical_json(params.to_dict()).encode()).hexdigest()


def deep_copy_dict(params: Params) -> dict:
    return copy.deepcopy(params.to_dict())
