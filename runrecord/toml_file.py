"""Read a TOML input file (bench, thresholds) with one clear error per way it can be bad."""

from __future__ import annotations

import tomllib
from pathlib import Path

from plant_rt.errors import ConfigError


def read_toml(path: str | Path, what: str, missing_hint: str = "",
              data: bytes | None = None) -> dict:
    """The parsed document; :class:`ConfigError` naming the file for anything else.
    ``data``: the file's bytes as read before (a copy kept when it was loaded)."""
    p = Path(path)
    try:
        raw = p.read_bytes() if data is None else data
        return tomllib.loads(raw.decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{what} {p} not found{missing_hint}") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} {p} is a directory, not a TOML file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{what} {p} is not UTF-8 text: {err}") from err
    except RecursionError:
        raise ConfigError(f"{what} {p} is nested too deeply to be a {what}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{what} {p} is not valid TOML: {err}") from err
    except ValueError as err:        # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{what} {p} is not valid TOML: {err}") from None
    except OSError as err:
        raise ConfigError(f"cannot read {what} {p}: {err}") from err
