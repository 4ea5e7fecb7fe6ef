"""One bench session under both front ends: settings, the session, its outcomes, sweeps.

``pytest testcases`` (hil/pytest_plugin) and ``hil run`` (hil/cli) make a
:class:`Session` from their options and leave the same evidence: ``runs/<session>/`` with
one MCAP log per run, ``session.mcap``, ``report.html`` and the ``runs/latest`` pointer.
"""

from hil.session.results import RefusedRun, ResultSet
from hil.session.session import Session
from hil.session.settings import SessionSettings

__all__ = ["RefusedRun", "ResultSet", "Session", "SessionSettings"]
