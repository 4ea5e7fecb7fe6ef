"""Bench file (TOML): which target, which link, which DUT, which timing.

Validated on load; every error names the file, the table and the key, and says
what is allowed. See ``bench.example.toml`` for a commented example.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from drivers.registry import KINDS, LinkSpec, transport
from plant_rt.errors import ConfigError
from plant_rt.params import PlantConfig

from hil.targets.base import TIMINGS
from hil.targets.kinds import BENCH_TARGET_KINDS, TARGET_KINDS
from runrecord.toml_file import read_toml

LINK_TYPES = KINDS

_SCHEMA = {
    "target": {"kind": str},
    "link": {"type": str, "url": str, "baudrate": int, "interface": str, "channel": str,
             "bitrate": int, "base_id": int},
    "dut": {"command": str, "expect_name": str, "startup_timeout_s": (int, float)},
    "timing": {"mode": str, "fs_hz": (int, float), "response_timeout_s": (int, float),
               "retries": int, "late_fraction_max": (int, float), "cpu": (int, str)},
    "station": {"operator": str, "name": str},
}

#: real time: a run with more late periods than this share is INCONCLUSIVE (the bench
#: broke its own timing contract, so neither PASS nor FAIL says anything of the DUT)
DEFAULT_LATE_FRACTION_MAX = 0.01


@dataclass(frozen=True)
class BenchConfig:
    path: str
    target: str = "emulated"
    #: None: the target's default (:func:`default_link`)
    link_type: str | None = None
    url: str | None = None            # hil: the port of the board (serial)
    baudrate: int = 12_000_000
    can_interface: str = "udp_multicast"
    can_channel: str = "239.74.163.2"
    can_bitrate: int | None = None
    #: CAN identifier = base_id + message id (None: 0x100); a DUT the bench starts learns
    #: it from its link spec (",base_id=0x200")
    can_base_id: int | None = None
    dut_command: str | None = None
    expect_name: str | None = None
    startup_timeout_s: float = 60.0
    timing: str = "lockstep"
    fs_hz: float = 10_000.0
    response_timeout_s: float = 1.0
    retries: int = 2
    late_fraction_max: float = DEFAULT_LATE_FRACTION_MAX
    #: real time: the CPU the bench loop and the DUT process it starts share ("auto": one
    #: no other session holds; "none": no pinning)
    cpu: int | str | None = "auto"
    operator: str | None = None       # [station] operator: who ran the session
    station: str | None = None        # [station] name: which bench

    def link_spec(self) -> LinkSpec | None:
        """The bench-side link of a real board (hil); None for a spawned DUT."""
        if not TARGET_KINDS[self.target].board:
            return None
        return transport(self.link_type or "serial").from_table({
            "url": self.url, "baudrate": self.baudrate, "interface": self.can_interface,
            "channel": self.can_channel, "bitrate": self.can_bitrate,
            "base_id": self.can_base_id})


def load_bench(path: str | Path) -> BenchConfig:
    """Read and validate a bench file."""
    where = str(Path(path))
    doc = read_toml(path, "bench file", " (copy bench.example.toml and edit it)")
    return parse_bench(doc, where)


def _cpu_setting(value):
    """[timing] cpu: a CPU number, "auto" or "none" (→ None); "bad" for anything else."""
    if isinstance(value, str):
        return {"auto": "auto", "none": None}.get(value, "bad")
    return value


def default_link(target: str, dut_command: str | None) -> str:
    """The link when neither the bench file nor ``--link`` names one.

    Our own DUT programs (the simulated DSP, the reference firmware's host build) get
    the local socket: the same COBS frames as a pty, lockstep 2.5–3× faster
    (docs/performance.md). A program of the user's (``[dut] command``) gets a pty, which
    any serial code opens; a board (hil) and QEMU (pil) are reached over serial.
    """
    return TARGET_KINDS[target].default_link(dut_command)


def parse_bench(doc: dict, where: str = "<bench>") -> BenchConfig:
    for table, value in doc.items():
        if table not in _SCHEMA:
            raise ConfigError(f"{where}: unknown table [{table}]; allowed are "
                              f"{', '.join('[' + t + ']' for t in _SCHEMA)}")
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: [{table}] must be a table")
        for key, v in value.items():
            types = _SCHEMA[table].get(key)
            if types is None:
                raise ConfigError(f"{where}: unknown key [{table}] {key}; allowed are "
                                  f"{', '.join(_SCHEMA[table])}")
            if isinstance(v, bool) or not isinstance(v, types):
                want = types.__name__ if isinstance(types, type) else "number"
                raise ConfigError(f"{where}: [{table}] {key} = {v!r} must be a {want}")
            if isinstance(v, int) and abs(v) > 10**15:
                raise ConfigError(f"{where}: [{table}] {key} = {v} is out of range")
    get = lambda t, k, d=None: doc.get(t, {}).get(k, d)  # noqa: E731
    kind = get("target", "kind", "emulated")
    _choice(where, "target", "kind", kind, BENCH_TARGET_KINDS)
    link_type = get("link", "type")
    if link_type is not None:
        _choice(where, "link", "type", link_type, LINK_TYPES)
    timing = get("timing", "mode", "lockstep")
    _choice(where, "timing", "mode", timing, TIMINGS)
    url = get("link", "url")
    board = TARGET_KINDS[kind].board
    if board and link_type == "socket":
        raise ConfigError(f"{where}: [link] type = \"socket\" connects only a DUT process "
                          "the bench starts itself (target emulated or sil); a board is "
                          "reached over serial or can")
    if board and (link_type or "serial") == "serial" and not url:
        raise ConfigError(f"{where}: [link] url is required for target '{kind}' on serial "
                          "(e.g. url = \"/dev/ttyUSB0\")")
    cfg = BenchConfig(
        path=where, target=kind, link_type=link_type, url=url,
        baudrate=get("link", "baudrate", 12_000_000),
        can_interface=get("link", "interface", "udp_multicast"),
        can_channel=get("link", "channel", "239.74.163.2"),
        can_bitrate=get("link", "bitrate"),
        can_base_id=get("link", "base_id"),
        dut_command=get("dut", "command") or None,
        expect_name=get("dut", "expect_name") or None,
        startup_timeout_s=float(get("dut", "startup_timeout_s", 60.0)),
        timing=timing, fs_hz=float(get("timing", "fs_hz", 10_000.0)),
        response_timeout_s=float(get("timing", "response_timeout_s", 1.0)),
        retries=get("timing", "retries", 2),
        late_fraction_max=float(get("timing", "late_fraction_max",
                                    DEFAULT_LATE_FRACTION_MAX)),
        cpu=_cpu_setting(get("timing", "cpu", "auto")),
        operator=get("station", "operator") or None, station=get("station", "name") or None)
    for table, key, value, lo, hi in (
            ("link", "baudrate", cfg.baudrate, 300, 100_000_000),
            ("timing", "fs_hz", cfg.fs_hz, 1, 100_000),
            ("timing", "response_timeout_s", cfg.response_timeout_s, 1e-3, 600),
            ("timing", "retries", cfg.retries, 0, 100),
            ("timing", "late_fraction_max", cfg.late_fraction_max, 0.0, 1.0),
            ("dut", "startup_timeout_s", cfg.startup_timeout_s, 0.1, 3600)):
        if not lo <= value <= hi:
            raise ConfigError(f"{where}: [{table}] {key} = {value!r} is out of range: "
                              f"must be {lo} … {hi}")
    paper_fs_hz = 1.0 / PlantConfig.ts_s
    if abs(cfg.fs_hz - paper_fs_hz) > 1e-6 * paper_fs_hz:
        raise ConfigError(f"{where}: [timing] fs_hz = {cfg.fs_hz:g}: every experiment runs at "
                          f"the paper's control rate, {paper_fs_hz:g} Hz (Ts = "
                          f"{PlantConfig.ts_s * 1e6:g} µs), and the bench paces and labels "
                          f"runs by it; fs_hz only states it for the link budget — set "
                          f"{paper_fs_hz:g} or leave it out")
    if cfg.cpu == "bad":
        raise ConfigError(f"{where}: [timing] cpu = {get('timing', 'cpu')!r} is not "
                          "allowed: a CPU number, \"auto\" (default) or \"none\"")
    if isinstance(cfg.cpu, int):
        from hil.dut.cpu_claim import check_cpu
        try:
            check_cpu(cfg.cpu)
        except ConfigError as err:
            raise ConfigError(f"{where}: [timing] {err}") from None
    if cfg.can_bitrate is not None and not 10_000 <= cfg.can_bitrate <= 8_000_000:
        raise ConfigError(f"{where}: [link] bitrate = {cfg.can_bitrate} is out of range: "
                          "must be 10000 … 8000000")
    if cfg.can_base_id is not None:
        from drivers.registry import check_base_id
        check_base_id(cfg.can_base_id, f"{where}: [link] base_id")
    if TARGET_KINDS[kind].bench_needs_command and not cfg.dut_command:
        raise ConfigError(f"{where}: target '{kind}' needs [dut] command = \"…\" (the program "
                          "to start; {link} is replaced by its link spec)")
    return cfg


def _choice(where, table, key, value, allowed):
    if value not in allowed:
        raise ConfigError(f"{where}: [{table}] {key} = {value!r} is not allowed: choose one of "
                          f"{', '.join(allowed)}")
