"""Session isolation: two benches on one host never score each other's frames.

* Two sessions (separate processes, started together and overlapping in time) give
  exactly the numbers of one session alone — switching digest, closed-loop metrics and
  the true-position record — over serial (a pty pair each) and over CAN
  (udp_multicast: each process draws and claims a multicast group of its own,
  drivers/can_channels.py, and its socket hears only that group).
* A foreign sender on a session's channel is counted in ``foreign_frames`` and never
  scored: ACTUATIONs with a seq the run has not sent leave the record bit-identical to
  the model target's (the run also reports them, so its verdict is INCONCLUSIVE).
* Two sessions forced onto one group by hand (the measured failure: both "ok" with wrong
  numbers) now report the other session's frames instead of finishing clean.
* A clean CAN run has its own udp_multicast echoes in ``echoes`` and every error counter
  at 0.

CAN tests run in a private network namespace with a multicast route on lo (tests/helpers.py
``run_in_netns``) and skip with the reason when one cannot be made.
"""

import json
import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import pytest

from helpers import run_in_netns

ROOT = Path(__file__).resolve().parent.parent
#: simulated seconds of E7 (realistic sensing: 3 frames down, 1 up per period); long
#: enough that two concurrent runs overlap for more than a second on 2 cores
SECONDS = 0.3
#: counters that must be 0 in a run the bench stands behind (hil/run/bench_contract.py)
ERROR_COUNTERS = ("crc_errors", "framing_errors", "unknown_ids", "wrong_direction",
                  "foreign_frames", "stale")

#: one session: ``python -c RUNNER LINK SECONDS BARRIER_DIR NAME PEERS [CHANNEL]``; waits
#: until PEERS sessions are ready (files in BARRIER_DIR), runs E7's first plan on the
#: emulated target, prints what must be equal as JSON. CHANNEL forces a CAN group.
RUNNER = textwrap.dedent(r"""
    import dataclasses, hashlib, json, os, sys, time
    link, seconds, barrier, name, peers = sys.argv[1:6]
    channel = sys.argv[6] if len(sys.argv) > 6 else None
    from hil.plan.experiments import EXPERIMENTS
    from hil.run.run_metrics import closed_loop_metrics
    from hil.plan.run_plan import plan_experiment
    from hil.targets.factory import TargetRequest, check_request
    from hil.targets.kinds import emulated_options
    from hil.targets.emulated import EmulatedTarget
    checked = check_request(TargetRequest(kind="emulated", link=link))
    options = emulated_options(checked.bench)
    if channel:
        options = dataclasses.replace(options, dut=dataclasses.replace(options.dut,
                                                                       can_channel=channel))
    plan = plan_experiment(dataclasses.replace(EXPERIMENTS["E7"],
                                               duration_s=float(seconds)))[0]
    target = EmulatedTarget(options)
    open(os.path.join(barrier, name), "w").close()
    while len(os.listdir(barrier)) < int(peers):
        time.sleep(0.005)
    t0 = time.time()
    r = target.run(plan)
    t1 = time.time()
    print(json.dumps({
        "name": name, "error": r.error, "complete": r.complete, "link": r.link,
        "channel": options.dut.can_channel if link == "can" else None,
        "digest": r.switching_digest,
        "theta": hashlib.sha256(r.data["theta_rad"].tobytes()).hexdigest(),
        "metrics": json.dumps(closed_loop_metrics(r.metrics), sort_keys=True),
        "stats": {k: v for k, v in r.link_stats.items() if k != "events_by_kind"},
        "events": r.link_stats.get("events_by_kind", {}), "t0": t0, "t1": t1}))
""")

#: alone, then two together; run as one script so that on CAN all three share one
#: network namespace (the host's routing stays untouched)
SESSIONS = textwrap.dedent(r"""
    import json, os, subprocess, sys, tempfile
    runner, link, seconds, cwd = sys.argv[1:5]
    channel = sys.argv[5:6]
    def start(peers, barrier, name):
        return subprocess.Popen([sys.executable, "-c", runner, link, seconds, barrier, name,
                                 str(peers), *channel], cwd=cwd, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    def result(p):
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-3000:]
        return json.loads(out.strip().splitlines()[-1])
    out = {}
    if not channel:
        with tempfile.TemporaryDirectory() as barrier:
            out["alone"] = result(start(1, barrier, "alone"))
    with tempfile.TemporaryDirectory() as barrier:
        a, b = start(2, barrier, "a"), start(2, barrier, "b")
        out["a"], out["b"] = result(a), result(b)
    from drivers.can_channels import held_groups
    out["held_after"] = held_groups()
    print(json.dumps(out))
""")


def sessions(link: str, channel: str | None = None) -> dict:
    args = [RUNNER, link, str(SECONDS), str(ROOT)] + ([channel] if channel else [])
    if link == "can":
        script = (f"import sys\nsys.argv = ['sessions'] + {args!r}\n" + SESSIONS)
        return run_in_netns(script, cwd=ROOT, timeout_s=600)
    out = subprocess.run([sys.executable, "-c", SESSIONS, *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def assert_same_numbers(res: dict) -> None:
    alone = res["alone"]
    for name in ("a", "b"):
        r = res[name]
        assert r["complete"] and not r["error"], (name, r["error"])
        for key in ("digest", "theta", "metrics"):
            assert r[key] == alone[key], f"session {name}: {key} differs from one alone"
    # the two really ran at the same time
    overlap = min(res["a"]["t1"], res["b"]["t1"]) - max(res["a"]["t0"], res["b"]["t0"])
    assert overlap > 0.5, f"the two sessions overlapped only {overlap:.3f} s"


def assert_clean(r: dict) -> None:
    bad = {k: r["stats"][k] for k in ERROR_COUNTERS if r["stats"][k]}
    assert not bad, f"session {r['name']}: {bad}, events {r['events']}"
    assert "retry" not in r["events"], r["events"]


def test_two_concurrent_serial_sessions_give_the_numbers_of_one_alone():
    res = sessions("serial")
    assert_same_numbers(res)
    for name in ("alone", "a", "b"):
        assert_clean(res[name])
        assert res[name]["stats"]["echoes"] == 0          # a pty loops nothing back


def test_two_concurrent_can_sessions_give_the_numbers_of_one_alone():
    res = sessions("can")
    assert_same_numbers(res)
    groups = {res[name]["channel"] for name in ("alone", "a", "b")}
    assert len({res["a"]["channel"], res["b"]["channel"]}) == 2, groups
    for name in ("alone", "a", "b"):
        r = res[name]
        assert r["link"] == "can" and r["channel"].startswith("239.")
        assert not r["channel"].startswith("239.74.163."), r["channel"]
        assert_clean(r)
        # own frames come back on udp_multicast: every one is an echo, none an error
        assert r["stats"]["echoes"] == r["stats"]["sent"] > 0, r["stats"]
    # the groups were given back when the sessions ended
    assert not groups & set(res["held_after"]), res["held_after"]


def test_two_sessions_forced_onto_one_can_group_report_each_other():
    """The measured failure (both 'ok', wrong numbers) made visible: with one group given
    by hand to both, each bench hears the other's frames and counts them."""
    res = sessions("can", channel="239.74.163.77")
    for name in ("a", "b"):
        s = res[name]["stats"]
        assert res[name]["channel"] == "239.74.163.77"
        assert s["wrong_direction"] + s["foreign_frames"] > 0, s


FOREIGN = textwrap.dedent(r"""
    import dataclasses, json, threading, time
    import can
    from drivers.protocol import Actuation, Ident, MsgId
    from drivers.can_link import DEFAULT_BASE_ID
    from hil.plan.experiments import EXPERIMENTS
    from hil.plan.run_plan import plan_experiment
    from hil.targets.factory import TargetRequest, check_request, open_target
    from hil.targets.model import ModelTarget
    N = 40
    checked = check_request(TargetRequest(kind="emulated", link="can"))
    group = checked.bench.can_channel
    plan = plan_experiment(dataclasses.replace(EXPERIMENTS["E7"], duration_s=%(seconds)r))[0]
    model = ModelTarget().run(plan)

    def inject():
        # another session's talker on our group: waits for our first sample, then sends
        # ACTUATIONs with seqs this run never sends (65000 + i)
        bus = can.Bus(interface="udp_multicast", channel=group)
        try:
            while True:
                f = bus.recv(30.0)
                if f is None or f.arbitration_id == DEFAULT_BASE_ID + MsgId.SENSOR_CUR:
                    break
            for i in range(N):
                bus.send(can.Message(arbitration_id=DEFAULT_BASE_ID + MsgId.ACTUATION,
                                     data=Actuation(seq=65000 + i, state=7).pack(),
                                     is_extended_id=False))
                time.sleep(0.002)
        finally:
            bus.shutdown()

    t = threading.Thread(target=inject)
    t.start()
    r = open_target(checked).run(plan)
    t.join()
    print(json.dumps({"digest": r.switching_digest, "model": model.switching_digest,
                      "complete": r.complete, "error": r.error, "n": N, "group": group,
                      "stats": r.link_stats, "periods": plan.periods}))
""")


def test_a_foreign_sender_on_the_channel_is_counted_and_never_scored():
    res = run_in_netns(FOREIGN % {"seconds": SECONDS}, cwd=ROOT)
    s = res["stats"]
    assert res["complete"], res["error"]
    assert res["periods"] < 65000                      # so no injected seq is ever ours
    assert s["foreign_frames"] == res["n"], s
    assert s["events_by_kind"].get("foreign_frame") == res["n"], s["events_by_kind"]
    # not one of them was taken as the DUT's answer: the run equals the model target
    assert res["digest"] == res["model"]
    assert s["stale"] == s["wrong_direction"] == 0, s


def test_a_bench_counts_an_ident_it_did_not_ask_for_as_foreign():
    """IDENT beyond the HELLOs sent (another session's DUT) is counted and dropped."""
    pytest.importorskip("can")
    from drivers.can_link import CanLink
    from drivers.protocol import Hello, Ident
    channel = f"isolation-{uuid.uuid4().hex}"
    bench = CanLink("virtual", channel, role="bench")
    dut = CanLink("virtual", channel, role="dut")
    try:
        bench.send(Hello(ts_ns=100_000, flags=1))
        assert dut.recv(1.0) == Hello(ts_ns=100_000, flags=1)
        ident = Ident(version=1, fw_major=1, fw_minor=0, name=b"SIMD")
        dut.send(ident)
        dut.send(Ident(version=1, fw_major=2, fw_minor=0, name=b"OTHR"))
        assert bench.recv(1.0) == ident
        assert bench.recv(0.05) is None
        assert bench.stats.foreign_frames == 1 and bench.stats.wrong_direction == 0
        assert "OTHR" in bench.events[-1].detail and bench.events[-1].kind == "foreign_frame"
    finally:
        bench.shutdown()
        dut.shutdown()


def test_each_process_claims_its_own_group_and_a_dead_ones_is_reclaimed(tmp_path,
                                                                       monkeypatch):
    from drivers import can_channels as cc
    monkeypatch.setattr(cc.tempfile, "gettempdir", lambda: str(tmp_path))
    draws = iter([5, 5, 6, 7])                   # the 2nd claim draws the 1st's group first
    rng = lambda n: next(draws)                  # noqa: E731
    first = cc.claim_group(rng)
    second = cc.claim_group(rng)
    assert first.held and second.held and first.group != second.group
    assert set(cc.held_groups()) == {first.group, second.group}
    assert cc.held_groups()[first.group] == os.getpid()
    first.release()
    first.release()                              # idempotent
    assert set(cc.held_groups()) == {second.group}
    second.release()
    # a session killed without releasing: its lock file stays, its flock is gone
    code = ("import sys, os; sys.path.insert(0, %r)\n"
            "from drivers import can_channels as cc\n"
            "cc.tempfile.gettempdir = lambda: %r\n"
            "c = cc.claim_group(lambda n: 9); print(c.group, flush=True); os._exit(9)"
            % (str(ROOT), str(tmp_path)))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    dead_group = out.stdout.strip()
    assert (tmp_path / cc.LOCK_DIR_NAME / f"{dead_group}.lock").exists()
    assert dead_group not in cc.held_groups()
    again = cc.claim_group(lambda n: 9)          # the same draw: reclaimed, not refused
    try:
        assert again.group == dead_group and again.held
    finally:
        again.release()
    assert not (tmp_path / cc.LOCK_DIR_NAME / f"{dead_group}.lock").exists()


def test_channel_choice_keeps_hand_given_channels_and_never_draws_them():
    from drivers import can_channels as cc
    assert cc.child_channel("udp_multicast", "239.74.163.9") == "239.74.163.9"
    assert cc.child_channel("socketcan", "vcan0") == "vcan0"
    for asked in ("auto", "", "239.74.163.2"):   # the old shared default means: our own
        group = cc.child_channel("udp_multicast", asked)
        assert group == cc.session_group() and not group.startswith("239.74.163.")
    assert len({cc.session_group(1), cc.session_group(2), cc.session_group()}) == 3
    assert cc.session_group(1) == cc.session_group(1)       # one per (process, tag)
    # the draw skips the hand-given 239.74.163.0/24 (and .0/.255 host parts)
    start = int(cc.HAND_GIVEN_NET[0]) - int(cc.SESSION_NET[0])
    draws = iter(range(start, start + 300))
    group = cc._draw_group(lambda m: next(draws))
    assert group == "239.74.164.1"
