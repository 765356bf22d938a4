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
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterator, Mapping

PAPER_FILE = "paper.toml"
ASSUMPTIONS_TABLE = "assumptions"


class ConfigError(ValueError):
    """A configuration or input error (exit code 2 at the CLI)."""

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 key: str | None = None):
        self.file, self.line, self.key, self.reason = file, line, key, message
        where = file or "<config>"
        if line is not None:
            where += f":{line}"
        prefix = f"{where}: " + (f"key '{key}': " if key else "")
        super().__init__(prefix + message)


class Params(Mapping[str, Any]):
    """An immutable nested parameter section with attribute access.

    ``params.cylinder.branch1.kcp``, ``params["current"]["kpi"]`` and
    ``params.get_path("velocity.kp")`` all work.  Lists are stored as tuples.
    """

    __slots__ = ("_data", "_path")

    def __init__(self, data: Mapping[str, Any], path: str = ""):
        frozen = {}
        for k, v in data.items():
            sub = f"{path}.{k}" if path else k
            if isinstance(v, Mapping):
                frozen[k] = Params(v, sub)
            elif isinstance(v, list):
                frozen[k] = tuple(v)
            else:
                frozen[k] = v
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

        Keys and types are always checked; ``check_domain=False`` skips the cross-key
        domain rules, for analyses that scan one loop's parameter beyond what the whole
        cascade's configuration would accept (e.g. the velocity sample time alone).
        """
        data = self.to_dict()
        flat = _defaults_flat()
        for dotted, value in overrides.items():
            _check_known(dotted, value, flat, source="<override>", line=None)
            _assign(data, dotted, value)
        if check_domain:
            validate(data, source="<override>", lines={})
        return Params(data)


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


# --------------------------------------------------------------------------- defaults

def _shipped_files() -> list:
    """paper.toml first, then every other shipped *.toml (e.g. plant.toml), sorted."""
    root = resources.files(__package__)
    names = sorted(p.name for p in root.iterdir() if p.name.endswith(".toml"))
    names.remove(PAPER_FILE)
    return [root.joinpath(n) for n in [PAPER_FILE] + names]


def _merge_new(into: dict, new: Mapping[str, Any], where: str) -> None:
    for k, v in new.items():
        if k in into and isinstance(into[k], dict) and isinstance(v, Mapping):
            _merge_new(into[k], v, f"{where}.{k}")
        elif k in into:
            raise RuntimeError(f"shipped configuration defines {where}.{k} twice")
        else:
            into[k] = copy.deepcopy(v)


@lru_cache(maxsize=1)
def _paper_document_cached() -> str:
    doc: dict = {}
    for f in _shipped_files():
        _merge_new(doc, tomllib.loads(f.read_text(encoding="utf-8")), f.name)
    return json.dumps(doc)


def _paper_document() -> dict:
    """The shipped files merged (parsed once per process; a fresh copy each call)."""
    return json.loads(_paper_document_cached())


def paper_defaults() -> dict:
    """The shipped design as a fresh nested dict (without the assumptions table)."""
    doc = _paper_document()
    doc.pop(ASSUMPTIONS_TABLE, None)
    return doc


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def _defaults_flat() -> dict[str, Any]:
    return _flatten(paper_defaults())


def known_keys() -> list[str]:
    """Every configuration key by its dotted name, sorted."""
    return sorted(_defaults_flat())


def assumptions() -> dict[str, str]:
    """Every value the paper does not print: dotted key -> one line of reasoning."""
    table = _paper_document().get(ASSUMPTIONS_TABLE, {})
    keys = set(_defaults_flat())
    missing = sorted(k for k in table if k not in keys)
    if missing:  # a packaging defect, caught by the tests
        raise RuntimeError(f"assumptions table names unknown keys: {missing}")
    return dict(sorted(table.items()))


# --------------------------------------------------------------------------- line map

_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")
_ASSIGN = re.compile(r"^\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=")


def key_lines(text: str) -> dict[str, int]:
    """Map dotted keys (and table names) to the 1-based line where they are set."""
    lines: dict[str, int] = {}
    table = ""
    for n, raw in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(raw)
        if m:
            table = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            lines.setdefault(table, n)
            continue
        m = _ASSIGN.match(raw)
        if m:
            key = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            full = f"{table}.{key}" if table else key
            lines.setdefault(full, n)
    return lines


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
    close = difflib.get_close_matches(key, list(candidates), n=1, cutoff=0.6)
    if not close:
        leaf = key.rsplit(".", 1)[-1]
        close = [c for c in candidates if c.rsplit(".", 1)[-1] == leaf][:1]
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_known(key: str, value: Any, flat: Mapping[str, Any], *, source: str, line: int | None):
    if key not in flat:
        tables = {k.rsplit(".", 1)[0] for k in flat}
        if key in tables:
            raise ConfigError(f"is a table of the configuration, expected its keys, e.g. '{key}.{next(k for k in sorted(flat) if k.startswith(key + '.')).rsplit('.', 1)[1]}'",
                              file=source, line=line, key=key)
        raise ConfigError("unknown key" + _suggest(key, flat), file=source, line=line, key=key)
    expected = _type_name(flat[key])
    found = _type_name(value)
    if expected != found:
        raise ConfigError(f"expected a {expected}, found a {found} ({value!r})",
                          file=source, line=line, key=key)
    if found == "number" and not math.isfinite(float(value)):
        raise ConfigError(f"expected a finite number, found {value!r}", file=source, line=line, key=key)
    if found == "list of numbers":
        if len(value) == 0:
            raise ConfigError("expected a non-empty list of numbers, found []", file=source, line=line, key=key)
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(float(item)):
                raise ConfigError(f"expected a list of finite numbers, found element {item!r}",
                                  file=source, line=line, key=key)


def _assign(data: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _domain_errors(data: Mapping[str, Any]) -> Iterator[tuple[str, str]]:
    """(key, message) for every value outside its domain."""
    flat = _flatten(data)
    for key, v in flat.items():
        leaf = key.rsplit(".", 1)[-1]
        if leaf == "sample_time" and not v > 0:
            yield key, f"expected a sample time > 0 s, found {v!r}"
        if leaf in ("time_constant", "solenoid_pole", "plant_gain", "ka1", "kb1", "ka3",
                    "area_ratio", "stroke", "delta1", "delta2", "delta3", "tau_i") and not v > 0:
            yield key, f"expected a value > 0, found {v!r}"
        if leaf in ("delay", "tau_d", "input_unit_mm") and not v >= 0:
            yield key, f"expected a value >= 0, found {v!r}"
        if leaf.endswith("rel_uncertainty") and not 0 <= v < 1:
            yield key, f"expected a fraction in [0, 1), found {v!r}"
    for n in range(1, 5):
        b = data["cylinder"][f"branch{n}"]
        z, p = b["zero"], b["pole"]
        # Eq. 4: Ccp(z) = Kcp (z + bcp)/(z + acp), -1 <= acp < bcp <= 1, i.e. zero = -bcp,
        # pole = -acp and so -1 <= zero < pole <= 1.
        if not (-1 <= z < p <= 1):
            bad = f"cylinder.branch{n}.zero" if not -1 <= z or z >= p else f"cylinder.branch{n}.pole"
            yield bad, (f"outside Eq. 4's domain -1 <= acp < bcp <= 1 (zero = -bcp, pole = -acp): "
                        f"expected -1 <= zero < pole <= 1, found zero = {z!r}, pole = {p!r}")
    cur = data["current"]
    if not -1 <= cur["zero"] < 1:
        yield "current.zero", f"expected a PI zero in [-1, 1) (inside the unit circle), found {cur['zero']!r}"
    den = cur["filter_den"]
    if len(den) < len(cur["filter_num"]) or den[0] == 0:
        yield "current.filter_den", "expected a proper filter (denominator degree >= numerator degree, leading coefficient non-zero)"
    vel = data["velocity"]
    for lo, hi in (("u_min", "u_max"), ("ui_min", "ui_max")):
        if not vel[lo] < vel[hi]:
            yield f"velocity.{lo}", f"expected velocity.{lo} < velocity.{hi}, found {vel[lo]!r} >= {vel[hi]!r}"
    valve = data["cylinder"]["valve"]
    if not valve["uc_min"] < 0 < valve["uc_max"]:
        yield "cylinder.valve.uc_max", f"expected uc_min < 0 < uc_max, found {valve['uc_min']!r}, {valve['uc_max']!r}"
    for side in ("a", "b"):
        t, p, pmax, tmin = (valve[f"i_{side}t"], valve[f"i_{side}p"], valve[f"i_{side}p_max"], valve[f"i_{side}t_min"])
        if not 0 <= tmin < t < p < pmax:
            yield f"cylinder.valve.i_{side}p", (f"expected 0 <= i_{side}t_min < i_{side}t < i_{side}p < i_{side}p_max (Fig. 7), "
                                                f"found {tmin!r}, {t!r}, {p!r}, {pmax!r}")
    for d in ("delta2", "delta3"):
        if not data["cylinder"][d] < valve["uc_max"]:
            yield f"cylinder.{d}", f"expected a control deadband below uc_max = {valve['uc_max']!r}, found {data['cylinder'][d]!r}"
    try:  # domain rules of the reference implementation's keys (plant.toml), when present
        from . import sim_rules
    except ImportError:
        return
    yield from sim_rules.domain_errors(data)


def validate(data: Mapping[str, Any], *, source: str, lines: Mapping[str, int]) -> None:
    for key, message in _domain_errors(data):
        raise ConfigError(message, file=source, line=lines.get(key), key=key)


# --------------------------------------------------------------------------- overrides

def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``KEY=VALUE`` with a TOML value (bare words are taken as strings)."""
    if "=" not in text:
        raise ConfigError(f"expected KEY=VALUE, found {text!r}", file="--set")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ConfigError(f"expected KEY=VALUE with a dotted key, found {text!r}", file="--set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if raw.lower() in ("nan", "+nan", "-nan", "inf", "+inf", "-inf"):
            value = float(raw)
        else:
            raise ConfigError(f"expected a TOML value (number, true/false, [list]), found {raw!r}",
                              file="--set", key=key) from None
    return key, value


# --------------------------------------------------------------------------- loading

def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Params:
    """The paper's design, a user's file merged over it, then ``KEY=VALUE`` overrides."""
    data = paper_defaults()
    flat = _flatten(data)
    lines: dict[str, int] = {}
    source = "<paper defaults>"
    if path is not None:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError("file not found", file=source) from None
        except IsADirectoryError:
            raise ConfigError("is a directory, expected a TOML file", file=source) from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", file=source) from None
        except OSError as exc:
            raise ConfigError(f"cannot be read ({exc.strerror})", file=source) from None
        try:
            user = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            m = re.search(r"line (\d+)", str(exc))
            raise ConfigError(f"malformed TOML: {exc}", file=source,
                              line=int(m.group(1)) if m else None) from None
        lines = key_lines(text)
        if ASSUMPTIONS_TABLE in user:
            raise ConfigError("the assumptions table belongs to the shipped design; a user file sets values only",
                              file=source, line=lines.get(ASSUMPTIONS_TABLE), key=ASSUMPTIONS_TABLE)
        for key, value in _flatten(user).items():
            _check_known(key, value, flat, source=source, line=lines.get(key))
            _assign(data, key, value)
        for key, value in user.items():  # a scalar given where a table is expected
            if key in {k.split(".")[0] for k in flat} and not isinstance(value, Mapping):
                raise ConfigError("is a table of the configuration, found a single value",
                                  file=source, line=lines.get(key), key=key)
    for item in overrides:
        key, value = parse_override(item)
        _check_known(key, value, flat, source="--set", line=None)
        _assign(data, key, value)
        lines[key] = None  # errors from --set name no line
    try:
        validate(data, source=source, lines=lines)
    except ConfigError as exc:
        if exc.key and lines.get(exc.key, 0) is None:
            raise ConfigError(exc.reason, file="--set", key=exc.key) from None
        if overrides and (path is None or exc.line is None):
            # a rule between keys broken by an override: name the overrides too
            given = ", ".join(str(o) for o in overrides)
            raise ConfigError(f"{exc.reason} (with --set {given}: change this key as well, or the override)",
                              file=source if path is not None else "--set", line=exc.line, key=exc.key) from None
        raise
    return Params(data)


def default_params() -> Params:
    """The shipped design (a fresh tree each call; cheap enough)."""
    return load_config(None)


def config_hash(params: Params) -> str:
    """SHA-256 of the resolved configuration's canonical JSON."""
    return hashlib.sha256(canonical_json(params.to_dict()).encode()).hexdigest()


def deep_copy_dict(params: Params) -> dict:
    return copy.deepcopy(params.to_dict())
