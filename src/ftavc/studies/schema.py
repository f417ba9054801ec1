"""Scenario files: the TOML schema, validation and variants.

A scenario is a TOML file with the sections below (every key optional unless noted;
defaults are filled in). Unknown sections or keys, wrong types and out-of-range
values raise :class:`ftavc.exceptions.ScenarioError` naming the key and what is
allowed, so that a user who copies a shipped scenario and edits one line gets a
precise message when the line is wrong.

Sections
--------
``[study]``        name, title, description, kind, figures (dissertation figures reproduced)
``[plant]``        the simulated structure (beam preset, modes, patch positions, damping,
                   mismatch, or the identified model)
``[plate]``        geometry and patches of the plate (``[plant] source = "plate"``)
``[identification]`` virtual laboratory and ARX settings (identified plants, ``sysid``)
``[controller]``   controller library: SOF (Levine-Athans) or H2, weights, design model
``[fdi]``          residual generator: Beard-Jones or parity, design model, eigenvalues
``[supervisor]``   hysteresis, debounce, latching/probing (a fixed threshold)
``[thresholds]``   the one threshold rule: a false-alarm target on fault-free runs
``[faults]``       the injected fault events (actuator, kind, onset, clearance)
``[parametric]``   a plant change (added mass) for parametric-fault studies
``[disturbance]``  band-limited white noise on the disturbance patch
``[noise]``        sensor noise
``[run]``          duration, simulation step, seed, the ``--quick`` duration
``[[variant]]``    named runs, each a set of overrides of the keys above
``[claim]``        what the study asserts, as checks on the metrics it writes
``[campaign]``     many-seed campaign (``ftavc campaign``): runs, random fault times /
                   magnitudes / actuators, calibration, the statistical claim

Actuators are numbered from 1 in scenario files (``actuator = 1`` is ``u1``), as in
the dissertation; the library uses 0-based indices internally.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ScenarioError
from .metric_names import KNOWN_METRICS, check_metric_names  # noqa: F401
from .schema_keys import (  # the tables, re-exported
    CHECK_KEYS,
    EVENT_KEYS,
    INF,
    SCHEMA,
    TOP_LEVEL,
    VARIANT_KEYS,
    Key,
)

__all__ = ["SCHEMA", "Key", "Scenario", "load_scenario", "parse_scenario", "merge"]


def _type_name(kind: str) -> str:
    return {
        "float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
        "floats": "a list of numbers", "ints": "a list of integers", "strs": "a list of strings",
        "float|floats": "a number or a list of numbers",
        "auto|float|floats": '"auto", "none", a number or a list of numbers',
    }.get(kind, kind)


def _range_text(key: Key) -> str:
    parts = []
    if key.min is not None:
        parts.append(f"{'>' if key.min_exclusive else '>='} {key.min:g}")
    if key.max is not None:
        parts.append(f"<= {key.max:g}")
    return " and ".join(parts)


def _check_number(where: str, v: Any, key: Key) -> None:
    if not math.isfinite(v) and not (v == INF and key.default == INF):
        raise ScenarioError(f"{where} = {v!r}: must be finite")
    if key.min is not None and (v < key.min or (key.min_exclusive and v == key.min)):
        raise ScenarioError(f"{where} = {v!r}: must be {_range_text(key)}")
    if key.max is not None and v > key.max:
        raise ScenarioError(f"{where} = {v!r}: must be {_range_text(key)}")


def _coerce(where: str, v: Any, key: Key) -> Any:
    kind = key.kind
    if v is None and key.nullable:
        return None
    if kind == "any":
        ok = (bool, int, float, str)
        if not (isinstance(v, ok) or (isinstance(v, list) and all(isinstance(x, ok)
                                                                   for x in v))):
            raise ScenarioError(f"{where} = {v!r}: must be a number, boolean, string or a "
                                "list of them")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where} = {v!r}: must be true or false")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(f"{where} = {v!r}: must be a string")
        if key.choices and v not in key.choices:
            allowed = ", ".join(repr(c) for c in key.choices)
            raise ScenarioError(f"{where} = {v!r}: must be one of {allowed}")
        return v
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{where} = {v!r}: must be an integer")
        _check_number(where, v, key)
        return v
    if kind == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(f"{where} = {v!r}: must be a number")
        v = float(v)
        _check_number(where, v, key)
        return v
    if kind in ("floats", "ints", "strs"):
        if not isinstance(v, list):
            raise ScenarioError(f"{where} = {v!r}: must be {_type_name(kind)}")
        item = Key(kind[:-1], None, "", key.choices, key.min, key.max, key.min_exclusive)
        return [_coerce(f"{where}[{i}]", x, item) for i, x in enumerate(v)]
    if kind == "auto|float|floats":
        if isinstance(v, str):
            if v not in ("auto", "none"):
                raise ScenarioError(f"{where} = {v!r}: must be {_type_name(kind)}")
            return v
        return _coerce(where, v, Key("float|floats", None, "", None, key.min, key.max,
                                     key.min_exclusive))
    if kind == "float|floats":
        if isinstance(v, list):
            return _coerce(where, v, Key("floats", None, "", None, key.min, key.max,
                                         key.min_exclusive))
        return _coerce(where, v, Key("float", None, "", None, key.min, key.max,
                                     key.min_exclusive))
    raise AssertionError(kind)  # pragma: no cover


def _unknown(where: str, what: str, name: str, allowed: Any) -> str:
    """The message for an unknown section / key: the close match first, then all allowed."""
    import difflib

    names = [str(a) for a in allowed]
    close = difflib.get_close_matches(str(name), names, n=1, cutoff=0.6)
    shown = f"[{name}]" if what == "section" else repr(name)
    hint = (f"; did you mean {'[' + close[0] + ']' if what == 'section' else repr(close[0])}?"
            if close else "")
    return f"{where}: unknown {what} {shown}{hint} (allowed {what}s: {', '.join(names)})"


def _table(where: str, data: Any, keys: Mapping[str, Key], required: tuple = ()) -> dict:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where} must be a table, got {data!r}")
    for k in data:
        if k not in keys:
            raise ScenarioError(_unknown(where, "key", k, keys))
    out = {}
    for k, spec in keys.items():
        if k in data:
            out[k] = _coerce(f"{where} {k}", data[k], spec)
        elif k in required:
            raise ScenarioError(f"{where}: missing required key {k!r} ({spec.doc})")
        else:
            out[k] = copy.deepcopy(spec.default)
    return out


def _events(where: str, data: Any, default_kind: str) -> list[dict]:
    if not isinstance(data, list):
        raise ScenarioError(f"{where} must be a list of tables like "
                            "{{ actuator = 1, onset = 0.2 }}")
    out = []
    for i, ev in enumerate(data):
        e = _table(f"{where}[{i}]", ev, EVENT_KEYS, required=("actuator", "onset"))
        if e["kind"] is None:
            e["kind"] = default_kind
        if e["clear"] <= e["onset"]:
            raise ScenarioError(f"{where}[{i}] clear = {e['clear']}: must be after onset = "
                                f"{e['onset']}")
        out.append(e)
    return out


def _checks(where: str, data: Any) -> list[dict]:
    if not isinstance(data, list):
        raise ScenarioError(f"{where} must be a list of tables like "
                            "{{ metric = 'main.detected', op = '==', value = true }}")
    out = []
    for i, c in enumerate(data):
        chk = _table(f"{where}[{i}]", c, CHECK_KEYS, required=("metric",))
        if chk["value"] is None and not chk["ref"]:
            raise ScenarioError(f"{where}[{i}]: give either 'value' or 'ref'")
        out.append(chk)
    return out


def _validate_body(data: Mapping[str, Any], where: str) -> dict:
    out: dict[str, Any] = {}
    for sec in data:
        if sec not in TOP_LEVEL:
            raise ScenarioError(_unknown(where, "section", sec, TOP_LEVEL))
    for sec, keys in SCHEMA.items():
        raw = data.get(sec, {})
        if not isinstance(raw, Mapping):
            raise ScenarioError(f"[{sec}] must be a table, got {raw!r}")
        plain = {k: s for k, s in keys.items() if s.kind not in ("events", "checks")}
        for k in raw:
            if k not in keys:
                raise ScenarioError(_unknown(f"[{sec}]", "key", k, keys))
        table = _table(f"[{sec}]", {k: v for k, v in raw.items() if k in plain}, plain)
        for k, s in keys.items():
            if s.kind == "events":
                table[k] = _events(f"[{sec}] {k}", raw.get(k, []), table["kind"])
            elif s.kind == "checks":
                table[k] = _checks(f"[{sec}] {k}", raw.get(k, []))
        out[sec] = table
    _cross_checks(out, where)
    _check_record_size(out)
    if "threshold" in data.get("supervisor", {}) and out["thresholds"]["rule"] != "fixed":
        raise ScenarioError("[supervisor] threshold is used only with [thresholds] rule = "
                            "'fixed' (the default rule sets the thresholds from "
                            "false_alarm_per_hour on fault-free runs); add [thresholds] "
                            "rule = 'fixed' or remove the threshold")
    return out


RECORD_BYTES_PER_SAMPLE = 512
"""Memory per simulated sample of a run (time series of ~20 channels, the engine's
buffers and the saved copies: 64 float64 values), for the size guard."""


def _check_record_size(s: dict) -> None:
    """Refuse a run whose record cannot fit in memory (``[run] duration / dt`` samples)."""
    from .._validation import check_memory

    run = s["run"]
    n = run["duration"] / run["dt"]
    check_memory(int(n * RECORD_BYTES_PER_SAMPLE),
                 f"[run] duration = {run['duration']:g} s at dt = {run['dt']:g} s "
                 f"({n:.3g} samples)")


def _cross_checks(s: dict, where: str) -> None:
    plant, ctrl, fdi = s["plant"], s["controller"], s["fdi"]
    npairs = len(plant["pairs"]) or {"m1": 3, "m4": 3, "sysid6": 6}[plant["preset"]]
    if plant["source"] in ("plate", "modal-file"):
        from .structures import check_structure

        npairs = check_structure(s, where)
    if plant["source"] == "model-file" or s["identification"]["dataset"]:
        from .build import check_sysid_files  # identified model / recording of the user's

        npairs = check_sysid_files(s, where) or npairs
    if plant["source"] in ("identified", "lab"):
        npairs = len(s["identification"]["pairs"])
        for i, p in enumerate(s["identification"]["pairs"]):
            if not 1 <= p <= 6:
                raise ScenarioError(f"[identification] pairs[{i}] = {p}: must be 1..6 (the "
                                    "six identification pairs)")
    for i, a in enumerate(ctrl["monitored"]):
        if not 1 <= a <= npairs:
            raise ScenarioError(f"[controller] monitored[{i}] = {a}: must be 1..{npairs} "
                                f"(the plant has {npairs} actuators)")
    for i, e in enumerate(s["faults"]["events"]):
        if e["actuator"] > npairs:
            raise ScenarioError(f"[faults] events[{i}] actuator = {e['actuator']}: must be "
                                f"1..{npairs} (the plant has {npairs} actuators)")
    if plant["mismatch_mode"] > plant["n_modes"]:
        raise ScenarioError(f"[plant] mismatch_mode = {plant['mismatch_mode']}: must be "
                            f"0..n_modes = {plant['n_modes']}")
    for sec, d in (("controller", ctrl), ("fdi", fdi)):
        if d["design_modes"] > plant["n_modes"] and plant["source"] in ("beam", "plate"):
            raise ScenarioError(f"[{sec}] design_modes = {d['design_modes']}: must be 0..n_modes"
                                f" = {plant['n_modes']} (0 = same as the plant)")
    band = s["disturbance"]["band_hz"]
    if len(band) != 2 or not 0 <= band[0] < band[1]:
        raise ScenarioError(f"[disturbance] band_hz = {band}: must be [low, high] with "
                            "0 <= low < high")
    thr = s["supervisor"]["threshold"]
    if isinstance(thr, list) and len(thr) not in (1, len(ctrl["monitored"])):
        raise ScenarioError(f"[supervisor] threshold has {len(thr)} values: give one, or one "
                            f"per monitored actuator ({len(ctrl['monitored'])})")
    ev = fdi["eigenvalues"]
    if ev and len(ev) != len(ctrl["monitored"]):
        raise ScenarioError(f"[fdi] eigenvalues has {len(ev)} values: give one per monitored "
                            f"actuator ({len(ctrl['monitored'])}) or none")
    for i, e in enumerate(s["faults"]["events"]):
        if e["onset"] >= s["run"]["duration"]:
            raise ScenarioError(f"[faults] events[{i}] onset = {e['onset']}: must be before "
                                f"[run] duration = {s['run']['duration']}")


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    """Deep merge of ``over`` into a copy of ``base`` (tables merge, values replace)."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


@dataclass
class Scenario:
    """A validated scenario: the base settings, the variants and the source text."""

    name: str
    settings: dict
    variants: list[dict] = field(default_factory=list)  # each {name, description, settings}
    text: str = ""
    source: str = "<string>"
    raw: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.settings["study"]["kind"]

    @property
    def primary(self) -> dict:
        for v in self.variants:
            if v["primary"]:
                return v
        return self.variants[0]

    def edited(self, fn: Callable[[dict], object]) -> Scenario:
        """A copy with ``fn(settings)`` applied to the base settings and to every variant's
        (an edit that must hold in every run of the study)."""
        out = copy.deepcopy(self)
        for st in [out.settings] + [v["settings"] for v in out.variants]:
            fn(st)
        return out

    def with_seed(self, seed: int | None) -> Scenario:
        if seed is None:
            return self
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(f"seed = {seed!r}: must be an integer >= 0")

        def reseed(st: dict) -> None:
            st["run"]["seed"] = seed
            st["identification"]["seed"] = -1  # derived from the run seed (build.identified)
        return self.edited(reseed)

    def quick(self) -> Scenario:
        """The ``--quick`` form: shorter records, fault times scaled alike."""

        def shorten(st: dict) -> None:
            _quicken(st)
            _quick_ident(st)
        return self.edited(shorten)


def _quicken(s: dict) -> None:
    run = s["run"]
    qd = run["quick_duration"]
    if not qd or qd >= run["duration"]:
        return
    scale = qd / run["duration"]
    if run["quick_scale"]:
        for e in s["faults"]["events"]:
            e["onset"] *= scale
            if math.isfinite(e["clear"]):
                e["clear"] *= scale
        s["parametric"]["onset"] *= scale
        run["settle"] *= scale
    run["duration"] = qd


def _quick_ident(s: dict) -> None:
    s["identification"]["quick"] = True


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML ``text``."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    if not raw:
        raise ScenarioError(f"{source}: the scenario is empty (no section, no key); a scenario "
                            "names at least what it runs and what it claims (ftavc study NAME "
                            "--print shows a complete one)")
    where = source
    try:
        body = {k: v for k, v in raw.items() if k != "variant"}
        settings = _validate_body(body, where)
        variants_raw = raw.get("variant", [])
        if not isinstance(variants_raw, list):
            raise ScenarioError("[[variant]] must be an array of tables")
        variants = []
        seen = set()
        for i, v in enumerate(variants_raw):
            if not isinstance(v, Mapping):
                raise ScenarioError(f"[[variant]] {i}: must be a table")
            for k in v:
                if k not in VARIANT_KEYS:
                    raise ScenarioError(_unknown(f"[[variant]] {i}", "key", k, VARIANT_KEYS))
            name = v.get("name")
            if not isinstance(name, str) or not name or not all(
                c.isalnum() or c in "-_" for c in name
            ):
                raise ScenarioError(f"[[variant]] {i}: 'name' must be a non-empty string of "
                                    f"letters, digits, '-' or '_', got {name!r}")
            if name in seen:
                raise ScenarioError(f"[[variant]] {i}: duplicate name {name!r}")
            seen.add(name)
            over = v.get("set", {})
            if not isinstance(over, Mapping):
                raise ScenarioError(f"[[variant]] {name!r} set must be a table of overrides")
            if "variant" in over:
                raise ScenarioError(f"[[variant]] {name!r}: variants cannot nest")
            try:
                vs = _validate_body(merge(body, over), where)
            except ScenarioError as exc:
                raise ScenarioError(f"[[variant]] {name!r}: {exc}") from None
            primary = v.get("primary", False)
            if not isinstance(primary, bool):
                raise ScenarioError(f"[[variant]] {name!r} primary must be true or false")
            variants.append({"name": name, "description": str(v.get("description", "")),
                             "settings": vs, "primary": primary, "set": dict(over)})
        if not variants:
            variants = [{"name": "main", "description": "", "settings": copy.deepcopy(settings),
                         "primary": True, "set": {}}]
        if sum(v["primary"] for v in variants) > 1:
            raise ScenarioError("[[variant]]: at most one variant may be primary = true")
        names = {v["name"] for v in variants}
        for i, c in enumerate(settings["claim"]["checks"]):
            for path in (c["metric"], c["ref"]):
                head = path.split(".", 1)[0]
                if (path and "." in path and head not in names and head != "study"
                        and settings["study"]["kind"] == "ftc"):
                    raise ScenarioError(f"[claim] checks[{i}]: {path!r} names variant {head!r};"
                                        " variants: " + ", ".join(sorted(names)))
        check_metric_names(settings, names)
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(source) else f"{source}: {msg}") from None
    name = settings["study"]["name"] or Path(source).stem
    settings["study"]["name"] = name
    for v in variants:
        v["settings"]["study"]["name"] = name
    return Scenario(name=name, settings=settings, variants=variants, text=text, source=source,
                    raw=raw)



def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"scenario {str(p)!r} is a directory, not a .toml file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {str(p)!r}: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario {str(p)!r} is not a text (UTF-8 TOML) file: byte "
                            f"{exc.start} is 0x{data[exc.start]:02x}") from None
    if "\x00" in text:
        raise ScenarioError(f"scenario {str(p)!r} is not a text (TOML) file: it contains NUL "
                            f"bytes (first at byte {text.index(chr(0))})")
    return parse_scenario(text, source=str(p))
