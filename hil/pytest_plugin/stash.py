"""The plugin's keys in ``config.stash``: one module, so the hooks of every part of the
plugin find the session without importing each other."""

from __future__ import annotations

import pytest

settings_key = pytest.StashKey["SessionSettings"]()
session_key = pytest.StashKey["Session"]()
report_key = pytest.StashKey[str]()
verdict_key = pytest.StashKey[str]()
unused_key = pytest.StashKey[list]()
