"""The Foxglove layout ``foxglove/pmsm-hil.layout.json`` against real run logs.

Every topic and field the layout names (Plot series, State Transitions paths, Raw
Messages / Table topic paths, their filters) must exist in run logs written the way the
bench writes them: a model-target run, one that trips (a ``trip`` event, a short block),
an emulated lockstep run (the DUT's loop time and response times) and an emulated
real-time run (bench lateness, ``late`` events), each read back with ``runrecord.read_run`` and with the mcap reader (channel schema and
messages). How the layout shows block messages, and what it cannot show, is in
docs/logs-and-reports.md, "Foxglove".
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import pytest

from hil.plan.experiments import EXPERIMENTS
from hil.run.log_run import write_run_log
from runrecord import BLOCK_CHANNELS, read_run
from runrecord.measurements import FAIL, INCONCLUSIVE, INFO, PASS, Limit, Measurement
from runrecord.schema import EVENT_TOPIC, MEASUREMENT_TOPIC

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "pmsm-hil.layout.json"

#: panel types the layout may use (foxglove/studio panelType names)
PANEL_TYPES = {"Plot", "StateTransitions", "RawMessages", "Table", "Tab"}
#: values the writer can put in a field a filter compares against
FILTER_VALUES = {(MEASUREMENT_TOPIC, "outcome"): {PASS, FAIL, INFO, INCONCLUSIVE}}


# --- the layout and its message paths ---------------------------------------------------

def load_layout() -> dict:
    return json.loads(LAYOUT.read_text(encoding="utf-8"))


def panel_type(panel_id: str) -> str:
    return panel_id.split("!", 1)[0]


def message_paths(layout: dict) -> list[tuple[str, str, str]]:
    """(panel id, config key, path) for every message path in the layout."""
    out = []
    for pid, cfg in layout["configById"].items():
        for item in cfg.get("paths", []):
            out.append((pid, "paths", item["value"]))
        if isinstance(cfg.get("xAxisPath"), dict) and cfg["xAxisPath"].get("value"):
            out.append((pid, "xAxisPath", cfg["xAxisPath"]["value"]))
        if cfg.get("topicPath"):
            out.append((pid, "topicPath", cfg["topicPath"]))
        if cfg.get("diffEnabled") and cfg.get("diffTopicPath"):
            out.append((pid, "diffTopicPath", cfg["diffTopicPath"]))
    return out


def is_reference_line(path: str) -> bool:
    """A Plot series whose value is a number is a horizontal line (foxglove/studio
    panels/Plot/config.ts, isReferenceLinePlotPathType), not a message path."""
    try:
        float(path)
    except ValueError:
        return False
    return True


_FIELD = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)")
_MODIFIER = re.compile(r"\.@[A-Za-z_][A-Za-z0-9_]*(\([^)]*\))?")
_INDEX = re.compile(r"\[(-?\d+|\$\w+)?(:(-?\d+|\$\w+)?)?\]")
_FILTER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_.]*)==(\"[^\"]*\"|'[^']*'|[^}]*)\}")


@dataclasses.dataclass
class MessagePath:
    topic: str
    fields: list[str]                       # field names, slices/indexes/modifiers stripped
    filters: list[tuple[list[str], str]]    # (field names relative to the message, value)


def parse_message_path(path: str) -> MessagePath:
    """Foxglove message path syntax: a topic (quoted when it holds dots), then ``.field``,
    ``[i]`` / ``[a:b]`` / ``[:]``, filters ``{field==value}`` and modifiers ``.@name``."""
    if path.startswith('"'):
        end = path.index('"', 1)
        topic, rest = path[1:end], path[end + 1:]
    else:
        m = re.match(r"[A-Za-z0-9_/~-]+", path)
        assert m, f"no topic in message path {path!r}"
        topic, rest = m.group(0), path[m.end():]
    fields: list[str] = []
    filters: list[tuple[list[str], str]] = []
    while rest:
        if m := _MODIFIER.match(rest):
            pass
        elif m := _FIELD.match(rest):
            fields.append(m.group(1))
        elif m := _INDEX.match(rest):
            pass
        elif m := _FILTER.match(rest):
            filters.append((fields + m.group(1).split("."), m.group(2).strip("\"'")))
        else:
            raise AssertionError(f"cannot parse {rest!r} in message path {path!r}")
        rest = rest[m.end():]
    return MessagePath(topic, fields, filters)


def named_paths() -> list[MessagePath]:
    return [parse_message_path(p) for _, _, p in message_paths(load_layout())
            if not is_reference_line(p)]


# --- run logs -----------------------------------------------------------------------------

E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)     # 500 periods, 5 blocks


def _log(r, path: Path) -> Path:
    log = write_run_log(r, E1, path, {"test": "test_foxglove_layout"})
    log.measurement(Measurement("itae_pos", r.metrics.get("itae_pos", float("nan")),
                                "rad·s²", Limit(high=1.0), 0.7771, "E1", r.controller))
    log.measurement(Measurement("note", 1.0, experiment="E1", controller=r.controller))
    log.finish()
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """Four real run logs, written once per module (about 4 s)."""
    from hil.targets.emulated import EmulatedOptions, run_emulated
    from hil.targets.model import run_once
    from plant_rt import PlantConfig, ProtectionParams
    d = tmp_path_factory.mktemp("foxglove")
    case, point = E1.cases[0], E1.points()[0]
    trips = PlantConfig(protection=ProtectionParams(max_current_a=30.0))
    return {
        "model": _log(run_once(E1, case, point, "aave"), d / "model.mcap"),
        # over-current after 54 periods: a "trip" event, one short block
        "model-trip": _log(run_once(E1, case, point, "aave", plant=trips), d / "trip.mcap"),
        "emulated-lockstep": _log(run_emulated(E1, case, point, "aave"), d / "lockstep.mcap"),
        "emulated-realtime": _log(run_emulated(
            E1, case, point, "aave", options=EmulatedOptions(timing="realtime")),
            d / "realtime.mcap"),
    }


def mcap_content(path: Path) -> tuple[dict, dict]:
    """(topic → JSON schema, topic → [(log_time_ns, payload)]) with the mcap reader."""
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {ch.topic: json.loads(summary.schemas[ch.schema_id].data)
                   for ch in summary.channels.values()}
        messages: dict[str, list] = {}
        for _, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data)))
    return schemas, messages


def schema_has(schema: dict, fields: list[str]) -> bool:
    node = schema
    for name in fields:
        while node.get("type") == "array" or "items" in node:
            node = node.get("items", {})
        props = node.get("properties")
        if not isinstance(props, dict) or name not in props:
            return False
        node = props[name]
    return True


def payload_get(payload, fields: list[str]):
    """The value at ``fields``; arrays are entered at their first element (``[:]``)."""
    value = payload
    for name in fields:
        while isinstance(value, list):
            value = value[0] if value else {}
        if not isinstance(value, dict) or name not in value:
            raise KeyError(name)
        value = value[name]
    return value


def numbers(value) -> list[float]:
    items = value if isinstance(value, list) else [value]
    return [v for v in items if isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(v)]


# --- tests ---------------------------------------------------------------------------------

def test_layout_is_a_well_formed_foxglove_layout():
    """The shape foxglove/studio reads (PanelsState: configById, layout tree of panel ids
    with direction/first/second/splitPercentage, Tab panels with tabs[].layout): every
    panel placed exactly once, every placed panel configured, known panel types."""
    layout = load_layout()
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes",
                           "playbackConfig"}
    configs = layout["configById"]
    placed: list[str] = []

    def walk(node):
        if isinstance(node, str):
            assert node in configs, f"layout places {node!r}, which has no config"
            placed.append(node)
            if panel_type(node) == "Tab":
                for tab in configs[node]["tabs"]:
                    assert tab["title"]
                    walk(tab["layout"])
            return
        assert set(node) <= {"first", "second", "direction", "splitPercentage"}, node
        assert node["direction"] in ("row", "column")
        assert 0 < node.get("splitPercentage", 50) < 100
        walk(node["first"])
        walk(node["second"])

    walk(layout["layout"])
    assert sorted(placed) == sorted(configs), "every configured panel is placed once"
    for pid, cfg in configs.items():
        assert panel_type(pid) in PANEL_TYPES, pid
        assert re.fullmatch(r"[A-Za-z]+![a-z0-9-]+", pid), pid
        if panel_type(pid) == "Plot":
            assert cfg["xAxisVal"] in ("timestamp", "index"), pid
            assert cfg["isSynced"] == (cfg["xAxisVal"] == "timestamp"), pid
            for item in cfg["paths"]:
                assert item["enabled"] is True and item["timestampMethod"] == "receiveTime"
                assert item["label"] and re.fullmatch(r"#[0-9a-f]{6}", item["color"])
                if not is_reference_line(item["value"]):
                    # the per-period arrays are plotted whole: [:] on a block field
                    mp = parse_message_path(item["value"])
                    assert item["value"].endswith("[:]"), item["value"]
                    assert mp.topic in BLOCK_CHANNELS and len(mp.fields) == 1
    # what the issue asks for: θ*/θ, ω, i_d/i_q, P, loop time (model and DUT), link,
    # and /measurements and /events in a message panel, on the whole-run tab
    plotted = {(p.topic, p.fields[0]) for pid, key, v in message_paths(layout)
               if panel_type(pid) == "Plot" and not is_reference_line(v)
               for p in [parse_message_path(v)]}
    assert plotted >= {("/reference", "theta_ref_rad"), ("/plant_state", "theta_rad"),
                       ("/plant_state", "omega_rad_s"), ("/plant_state", "i_d_a"),
                       ("/plant_state", "i_q_a"), ("/horizon", "horizon"),
                       ("/loop_time", "f2812_model_us"), ("/loop_time", "loop_time_dut_us"),
                       ("/link", "response_us"), ("/link", "bench_lateness_us")}
    message_panels = {parse_message_path(v).topic for pid, key, v in message_paths(layout)
                      if panel_type(pid) in ("RawMessages", "Table")}
    assert message_panels >= {EVENT_TOPIC, MEASUREMENT_TOPIC}


def test_message_path_parser():
    p = parse_message_path('/measurements{outcome=="FAIL"}')
    assert (p.topic, p.fields, p.filters) == ("/measurements", [], [(["outcome"], "FAIL")])
    p = parse_message_path("/plant_state.theta_rad[:]")
    assert (p.topic, p.fields) == ("/plant_state", ["theta_rad"])
    p = parse_message_path('"/a.b".items[1:3]{id==4}.x.@abs')
    assert (p.topic, p.fields, p.filters) == ("/a.b", ["items", "x"], [(["items", "id"], "4")])
    with pytest.raises(AssertionError, match="cannot parse"):
        parse_message_path("/plant_state theta")


@pytest.mark.parametrize("kind", ["model", "model-trip", "emulated-lockstep",
                                  "emulated-realtime"])
@pytest.mark.timing
def test_every_topic_and_field_the_layout_names_is_in_the_run_log(logs, kind):
    path = logs[kind]
    rec = read_run(path)
    # a real-time run on this machine may trip too (late periods hold the inverter state)
    assert not (rec.truncated or rec.read_error or rec.malformed), rec.incomplete_reason
    assert rec.complete or kind in ("model-trip", "emulated-realtime")
    schemas, messages = mcap_content(path)
    read_back = {EVENT_TOPIC: rec.events, MEASUREMENT_TOPIC: rec.measurements}
    for mp in named_paths():
        assert mp.topic in schemas, f"{kind}: no channel {mp.topic}"
        for fields in [mp.fields] + [f for f, _ in mp.filters]:
            if not fields:
                continue
            assert schema_has(schemas[mp.topic], fields), \
                f"{kind}: the {mp.topic} schema has no {'.'.join(fields)}"
            # one message of the topic (the mcap reader), when the run logged any
            if mp.topic in messages:
                payload_get(messages[mp.topic][0][1], fields)
            # and runrecord.read_run
            if mp.topic in BLOCK_CHANNELS:
                assert fields[0] in BLOCK_CHANNELS[mp.topic] and fields[0] in rec.data
                assert len(rec.data[fields[0]]) == rec.result["periods"]
            elif read_back.get(mp.topic):
                payload_get(read_back[mp.topic][0], fields)
        for fields, value in mp.filters:
            allowed = FILTER_VALUES.get((mp.topic, ".".join(fields)))
            assert allowed is not None, f"which values can {mp.topic}.{fields} hold?"
            assert value in allowed, f"{mp.topic}{{{'.'.join(fields)}=={value}}} never matches"


def test_every_topic_has_messages_and_every_series_numbers_in_some_log(logs):
    """Not one named topic is empty in all the logs, and every plotted series has
    numbers (not only nulls) in at least one: the model target logs the DUT fields as
    null, lockstep logs no lateness, real time logs a response only for periods answered
    in time."""
    contents = {kind: mcap_content(path)[1] for kind, path in logs.items()}
    for mp in named_paths():
        assert any(contents[k].get(mp.topic) for k in contents), f"{mp.topic} is empty"
        if mp.topic in BLOCK_CHANNELS:
            got = {k: sum(len(numbers(payload_get(p, mp.fields)))
                          for _, p in contents[k].get(mp.topic, []))
                   for k in contents}
            assert any(got.values()), f"{mp.topic}.{mp.fields[0]} is null in every log"
    assert {p["kind"] for _, p in contents["model-trip"][EVENT_TOPIC]} == {"trip"}
    outcomes = {p["outcome"] for c in contents.values() for _, p in c[MEASUREMENT_TOPIC]}
    assert outcomes <= FILTER_VALUES[(MEASUREMENT_TOPIC, "outcome")]


def test_log_times_are_what_the_layout_assumes(logs):
    """Timestamp plots put a message at its log time: a block's at its first period
    (``t0_s``, the 100 values of the block share it), events at ``time_s``, every
    measurement at t = 0 (so the Table panel shows the last one)."""
    for kind, path in logs.items():
        _, messages = mcap_content(path)
        for topic in BLOCK_CHANNELS:
            for log_time, payload in messages.get(topic, []):
                assert log_time == max(0, round(payload["t0_s"] * 1e9)), (kind, topic)
                assert payload["ts_s"] == 1e-4
                assert all(len(payload[f]) <= 100 for f in BLOCK_CHANNELS[topic] if f in payload)
        for log_time, payload in messages.get(EVENT_TOPIC, []):
            assert log_time == max(0, round(payload["time_s"] * 1e9))
        assert [t for t, _ in messages[MEASUREMENT_TOPIC]] == [0, 0]


def test_loop_time_reference_line_is_one_sampling_period(logs):
    lines = [(pid, v) for pid, key, v in message_paths(load_layout()) if is_reference_line(v)]
    assert lines and all(pid.startswith("Plot!loop-time") for pid, _ in lines)
    ts_s = {p["ts_s"] for path in logs.values()
            for _, p in mcap_content(path)[1]["/loop_time"]}
    assert {float(v) for _, v in lines} == {1e6 * t for t in ts_s} == {100.0}


# --- what Foxglove Studio's JSON-schema parser accepts -------------------------------------

def foxglove_studio_schema_error(schema: dict, type_name: str = "",
                                 key_path: tuple[str, ...] = ()) -> str | None:
    """The error Foxglove Studio's parseJsonSchema throws for ``schema`` (its message), None
    if it parses. A port of foxglove/studio packages/mcap-support/src/parseJsonSchema.ts
    (commit 9abf665, the open-source Studio; lichtblick-suite/lichtblick d99b475 is the
    same). McapIndexedIterableSource drops a channel whose schema throws: its topic is
    not listed and its messages are never read."""
    if schema.get("type") != "object":
        return (f'Expected "type": "object" for schema {type_name}, '
                f'got {_js(schema.get("type"))}')
    props = schema.get("properties")
    if not isinstance(props, dict):       # Object.entries(undefined)
        return "TypeError: Cannot convert undefined or null to object"
    for field, fs in props.items():
        key = ".".join(key_path + (field,))
        if isinstance(fs.get("oneOf"), list):
            if all(isinstance(a.get("const"), (int, float)) for a in fs["oneOf"]):
                continue
            return f"Unsupported type for {key}: oneOf alternatives must have number values"
        t = fs.get("type")
        if t == "string":
            if fs.get("contentEncoding") not in (None, "base64"):
                return f"Unsupported contentEncoding {_js(fs['contentEncoding'])} in {key}"
        elif t in ("boolean", "number", "integer"):
            pass
        elif t == "object":
            if err := foxglove_studio_schema_error(fs, f"{type_name}.{field}",
                                                   key_path + (field,)):
                return err
        elif t == "array":
            items = fs.get("items") or {}
            it = items.get("type")
            if it == "object":
                if err := foxglove_studio_schema_error(items, f"{type_name}.{field}",
                                                       key_path + (field,)):
                    return err
            elif it == "string" and items.get("contentEncoding") is not None:
                return (f"Unsupported contentEncoding {_js(items['contentEncoding'])} "
                        f"for array item {key}")
            elif it not in ("boolean", "string", "number", "integer"):
                return f"Unsupported type {_js(it)} for array item {key}"
        else:
            return f"Unsupported type {_js(t)} for {key}"
    return None


def _js(value) -> str:
    """JSON.stringify; undefined stays undefined."""
    return "undefined" if value is None else json.dumps(value, separators=(",", ":"))


def test_the_foxglove_studio_schema_port_matches_its_source():
    assert foxglove_studio_schema_error(
        {"type": "object", "properties": {"a": {"type": "array", "items": {"type": "number"}},
                                          "b": {"type": "string"}}}) is None
    assert foxglove_studio_schema_error(
        {"type": "object", "properties": {"x": {"type": "array",
                                                "items": {"type": ["number", "null"]}}}}) \
        == 'Unsupported type ["number","null"] for array item x'
    assert foxglove_studio_schema_error(
        {"type": "object", "properties": {"o": {"type": "object", "properties": {
            "p": {"type": ["number", "null"]}}}}}) == 'Unsupported type ["number","null"] for o.p'
    assert "Cannot convert undefined" in foxglove_studio_schema_error({"type": "object"})


def test_foxglove_studio_loads_every_channel_the_layout_names(logs):
    schemas, _ = mcap_content(logs["model"])
    rejected = {mp.topic: foxglove_studio_schema_error(schemas[mp.topic], mp.topic.strip("/"))
                for mp in named_paths()}
    # the schemas once typed items ["number", "null"]: Foxglove dropped every block channel
    # and /measurements ('Unsupported type ["number","null"] for array item theta_rad')
    assert not {t: e for t, e in rejected.items() if e}
