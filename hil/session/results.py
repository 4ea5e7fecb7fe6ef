"""What one ``Session.run`` gives back: the runs of an experiment, and the ones refused."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RefusedRun:
    """A run the DUT would not be configured for (protocol v2: a setting, a controller
    or a value it does not take). It was never made, so it has no log: only its labels
    and the DUT's reason, which both front ends print and the session log keeps."""

    experiment: str
    case: str
    point: str
    controller: str
    reason: str

    @classmethod
    def of(cls, plan, err: Exception) -> "RefusedRun":
        return cls(experiment=plan.experiment.id, case=plan.case.label,
                   point=plan.point.label, controller=plan.controller, reason=str(err))

    def summary(self) -> dict:
        """The run's entry in ``hil run --json``: labels, ``status`` and ``refused``."""
        return {"experiment": self.experiment, "case": self.case, "point": self.point,
                "controller": self.controller, "status": "REFUSED", "refused": self.reason}


class ResultSet(list):
    """The runs of one experiment, with lookup by controller/case/point.

    Every run a test reads (by :meth:`get`, iteration or index) is noted for that test,
    so that a test that used an INCONCLUSIVE run is reported INCONCLUSIVE. Runs the DUT
    refused are in :attr:`refused`, not in the list.
    """

    def __init__(self, runs=(), on_use=None, refused=()):
        super().__init__(runs)
        self._on_use = on_use
        self.refused: tuple[RefusedRun, ...] = tuple(refused)

    def _used(self, runs):
        if self._on_use is not None:
            self._on_use(runs)
        return runs

    def __iter__(self):
        return iter(self._used(list(super().__iter__())))

    def __getitem__(self, index):
        got = super().__getitem__(index)
        self._used(got if isinstance(index, slice) else [got])
        return got

    def get(self, controller=None, case=None, point=None):
        everything = list(super().__iter__())
        found = [r for r in everything if (controller is None or r.controller == controller)
                 and (case is None or r.case == case) and (point is None or r.point == point)]
        if len(found) != 1:
            raise LookupError(f"{len(found)} runs match controller={controller} case={case} "
                              f"point={point} (have: "
                              f"{[(r.controller, r.case, r.point) for r in everything]})")
        return self._used(found)[0]
