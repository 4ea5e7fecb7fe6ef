"""What a test gets from the ``campaign`` fixture: the campaign and its measurements.

The campaign's measurements are made once, when it ends (hil/session/campaign_verdicts.py);
a test reads the ones it asserts on with :meth:`CampaignOutcome.get`, which notes the read
for that test — the thresholds key it applied, the JUnit property and, for a claim within
the noise, the test's INCONCLUSIVE reason — exactly as ``measure`` does for a single run.
"""

from __future__ import annotations

from hil.session.campaign import CampaignResult


class CampaignOutcome:
    def __init__(self, result: CampaignResult, measurements: list, on_read):
        self.result = result
        self.measurements = list(measurements)
        self._on_read = on_read

    def names(self) -> list[tuple[str, str]]:
        return [(m.name, m.controller) for m in self.measurements]

    def get(self, name: str, controller: str):
        """The measurement whose name starts with ``name`` (``"itae_pos pass rate"``,
        ``"itae_pos gain over nmpsc"``) for ``controller``; a LookupError lists the
        ones there are (a limit the thresholds file does not have has none)."""
        found = [m for m in self.measurements if m.controller == controller
                 and m.name.startswith(name)]
        if len(found) != 1:
            raise LookupError(f"{len(found)} campaign measurements match {name!r} of "
                              f"{controller!r}; there are: {self.names()}")
        return self._on_read(found[0])
