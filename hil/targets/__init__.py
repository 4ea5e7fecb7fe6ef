"""The target ladder: where the controller runs (see :mod:`hil.targets.base`).

``open_target(TargetRequest(...))`` (:mod:`hil.targets.factory`) is the one way to
make one; :data:`hil.targets.kinds.TARGET_KINDS` lists the rungs.
"""
