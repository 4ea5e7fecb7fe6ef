"""Did the bench keep its own contract during a run? If not, the run is INCONCLUSIVE.

A verdict on the DUT is only worth something when the bench itself behaved: every
period answered on time (real time), no period re-sent (lockstep), no corrupted,
unknown or misdirected frame, no frame of another session on the bus. A run that
broke any of these may show a FAIL the DUT did not cause, or a PASS it did not earn,
so it is neither: :func:`contract_breaches` says why, in words a lab engineer can act
on, and the run's result carries the reasons (``RunResult.inconclusive``).
"""

from __future__ import annotations

#: link counters that must stay 0 in a run the bench stands behind: (counter, what it is)
LINK_FAULTS = (("crc_errors", "frame(s) with a bad CRC"),
               ("framing_errors", "undecodable frame(s)"),
               ("unknown_ids", "frame(s) with an unknown message id"),
               ("wrong_direction", "frame(s) addressed to the wrong side"),
               ("foreign_frames", "frame(s) of another session on the bus"))


def contract_breaches(link_stats: dict | None, *, periods: int, timing: str,
                      late_fraction_max: float) -> tuple[str, ...]:
    """Why a run over a link is INCONCLUSIVE (empty: the bench kept its contract).

    ``late_fraction_max`` is the bench file's ``[timing] late_fraction_max`` (default
    1 %); it applies to real-time runs, where a late period holds the previous state.
    A lockstep run has no late periods; a re-sent period (a lost or corrupted answer)
    breaks its contract instead.
    """
    if not link_stats:
        return ()
    out = []
    late = int(link_stats.get("late") or 0)
    if timing == "realtime" and periods > 0 and late / periods > late_fraction_max:
        out.append(f"{late} of {periods} periods late ({100 * late / periods:.2f} %, above "
                   f"the bench's limit of {100 * late_fraction_max:g} %, [timing] "
                   "late_fraction_max)")
    retries = int((link_stats.get("events_by_kind") or {}).get("retry") or 0)
    if retries:
        out.append(f"{retries} lockstep re-send(s): answers were lost or corrupted")
    for counter, what in LINK_FAULTS:
        n = int(link_stats.get(counter) or 0)
        if n:
            out.append(f"{n} {what}")
    return tuple(out)
