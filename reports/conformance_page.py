"""The HTML conformance report of one DUT (``hil conformance --html``): a page a lab files.

It is drawn from the kit's JSON document alone (``ConformanceResult.as_dict``), as every
page of this package is drawn from records, never from the bench's objects: the header
names the DUT, its build, the target and link it was reached on and the bench's version
(package version and code hash), then one table per clause family.
"""

from __future__ import annotations

from reports.render import generated_now, render, stylesheet

_CLASSES = {"PASS": "pass", "FAIL": "fail"}


def render_conformance(doc: dict) -> str:
    families: dict[str, list] = {}
    for o in doc["outcomes"]:
        families.setdefault(o["family"], []).append({**o, "cls": _CLASSES.get(o["verdict"], "")})
    counts = [(name, n) for name, n in doc["counts"].items() if n]
    failed = doc["counts"].get("FAIL", 0)
    verdict = {"cls": "pass", "text": "CONFORMS: every clause the DUT claims passed"} \
        if doc["passed"] else {"cls": "fail", "text": f"DOES NOT CONFORM: {failed} clause "
                               f"outcome(s) failed" if failed else "NOTHING CHECKED PASSED"}
    header = [("DUT", f"{doc['dut']} (build {doc['build']})"),
              ("reached as", f"target {doc['target']}, link {doc['link']}, lockstep"),
              ("bench", doc["bench"]), ("started", doc["started"]),
              ("took", f"{doc['wall_s']:g} s"),
              ("fixed-point tolerance", f"itae_pos within {doc['itae_tolerance']:g} (relative) "
               "where the switching digest differs" if doc["itae_tolerance"] else
               "none: every run's switching digest must equal the model target's"),
              ("generated", generated_now())]
    if doc["quick"]:
        header.append(("quick", "--quick: the slow clauses were skipped"))
    return render("conformance.html.j2", title=f"Protocol conformance: {doc['dut']}",
                  css=stylesheet("report.css"), header=header, verdict=verdict,
                  counts=counts, families=list(families.items()))
