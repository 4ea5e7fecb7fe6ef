"""Acceptance thresholds from TOML (``testcases/thresholds.toml``).

    [E1.itae_pos.aave]
    max = 0.855           # and/or min
    unit = "rad·s²"
    why = "paper value + 10 %"

Keys are experiment → metric → controller. Every entry needs a limit (min/max),
a unit and a reason; unknown keys are errors that name the entry. The paper's value
is not repeated here: it comes from the experiment's paper table (one source).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from plant_rt.errors import ConfigError

from runrecord.measurements import Limit
from runrecord.toml_file import read_toml

_KEYS = {"min", "max", "unit", "why"}


@dataclass(frozen=True)
class Threshold:
    experiment: str
    metric: str
    controller: str
    limit: Limit
    unit: str
    why: str


def load_thresholds(path: str | Path, data: bytes | None = None
                    ) -> dict[tuple[str, str, str], Threshold]:
    """Read and check a thresholds file (``data``: its bytes as read when the session
    loaded it, so a later edit of the file changes nothing). One with no entry at all is
    an error: every measurement would then fail on its missing limit, one by one,
    inside the tests."""
    p = Path(path)
    doc = read_toml(p, "thresholds file", data=data)
    entries = parse_thresholds(doc, str(p))
    if not entries:
        raise ConfigError(f"{p}: no thresholds entries; each is a table "
                          "[EXPERIMENT.metric.controller] with min and/or max, unit and why "
                          "(see testcases/thresholds.toml)")
    return entries


#: the top-level table of a thresholds file that is not an experiment: how a campaign
#: (``--campaign N``) judges these limits (hil/session/campaign_rules.py reads it)
CAMPAIGN_TABLE = "campaign"


def campaign_table(path: str | Path, data: bytes | None = None) -> dict:
    """The file's ``[campaign]`` table as written ({} when it has none); checked by
    :mod:`hil.session.campaign_rules`, which knows what a campaign varies."""
    doc = read_toml(Path(path), "thresholds file", data=data)
    table = doc.get(CAMPAIGN_TABLE, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{CAMPAIGN_TABLE}] must be a table")
    return table


def parse_thresholds(doc: dict, where: str = "<thresholds>") -> dict:
    out = {}
    for exp, metrics in doc.items():
        if exp == CAMPAIGN_TABLE:
            continue
        if not isinstance(metrics, dict):
            raise ConfigError(f"{where}: [{exp}] must be a table of metrics")
        for metric, controllers in metrics.items():
            if not isinstance(controllers, dict):
                raise ConfigError(f"{where}: [{exp}.{metric}] must be a table of controllers")
            for ctrl, entry in controllers.items():
                name = f"[{exp}.{metric}.{ctrl}]"
                if not isinstance(entry, dict):
                    raise ConfigError(f"{where}: {name} must be a table with min/max, unit, "
                                      "why")
                unknown = set(entry) - _KEYS
                if "paper" in unknown:
                    raise ConfigError(f"{where}: {name} has a paper value: paper values live "
                                      "in one place, the experiment's paper table "
                                      "(hil/plan/experiments.py); remove paper = … here")
                if unknown:
                    raise ConfigError(f"{where}: {name} has unknown key(s) "
                                      f"{', '.join(sorted(unknown))}; allowed are "
                                      f"{', '.join(sorted(_KEYS))}")
                for req in ("unit", "why"):
                    if not isinstance(entry.get(req), str):
                        raise ConfigError(f"{where}: {name} needs {req} = \"…\"")
                for num in ("min", "max"):
                    v = entry.get(num)
                    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                        raise ConfigError(f"{where}: {name} {num} = {v!r} must be a number")
                try:
                    limit = Limit(low=entry.get("min"), high=entry.get("max"))
                except ConfigError as err:
                    raise ConfigError(f"{where}: {name}: {err}") from None
                out[(exp, metric, ctrl)] = Threshold(exp, metric, ctrl, limit, entry["unit"],
                                                     entry["why"])
    return out
