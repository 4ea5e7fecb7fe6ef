"""The conformance kit: does a DUT keep every clause of docs/protocol.md?

``hil conformance`` and ``testcases/test_protocol_conformance.py`` run :func:`kit.check_conformance`
against a DUT reached as any test run reaches it; each clause (:mod:`clauses`) is checked
frame by frame (:mod:`wire_checks`, through :mod:`probe`) or by short runs against the
model target (:mod:`run_checks`).
"""
