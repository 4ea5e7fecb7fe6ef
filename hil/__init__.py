"""The bench: everything between the plant emulator and the report.

Its subpackages are its layers, each importing only those below it (the
``[tool.importlinter]`` contracts in pyproject.toml, docs/architecture.md):

* ``cli``, ``pytest_plugin`` — the two front ends, thin over
* ``session`` — one bench session: target, run logs, verdict bookkeeping, report;
* ``targets`` — the target ladder (model, emulated, sil, pil, hil) and its builds;
* ``dut`` — DUT processes, their handshake and CPU claims; ``run`` — one run: recorder,
  result, metrics, the bench contract, its MCAP log;
* ``plan`` — the paper's content: experiments, references, sensing chain, run plans;
* ``errors`` — the error tree.
"""
