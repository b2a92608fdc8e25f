"""The loop's contracts with its blocks and its executive (issue 22): the optional capabilities are found once, when
the loop is built (named protocols of marths.blocks, never an attribute probe in marths/loop), and the executive
owns the run's states, the interlocks' actions, the ramps' counts and the clock's deadline watchdog."""

import ast
from pathlib import Path

import numpy as np
import pytest

from marths.errors import ConfigError, InterlockError
from marths.loop import executive as exe
from marths.loop.hybrid import Capabilities, check_rates

LOOP = Path(__file__).resolve().parents[1] / "src" / "marths" / "loop"
DT = 1e-3


def test_the_loop_probes_no_block_for_an_attribute():
    """getattr/hasattr in marths/loop only on modules (what the platform offers), never on a block."""
    found = []
    for f in sorted(LOOP.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            call = isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            if call and node.func.id in ("getattr", "hasattr"):
                first = node.args[0] if node.args else None
                if not (isinstance(first, ast.Name) and first.id in ("os", "signal")):
                    found.append(f"{f.name}:{node.lineno}")
    assert found == []


class Plant:
    def prepare(self, n):
        self.n = n

    def health(self):
        return None


class Remote:
    finished, finish_reason, fault = False, "", ""

    def start(self):
        pass


class Storm:
    def deadline_delay_s(self, k):
        return 0.0


def test_capabilities_are_the_bound_methods_or_none():
    plant, sub, storm = Plant(), Remote(), Storm()
    caps = Capabilities.of(sub, plant, storm, None)
    assert caps.prepare == plant.prepare and caps.health == plant.health and caps.start == sub.start
    assert caps.deadline_delay == storm.deadline_delay_s and caps.ends and not caps.multirate
    assert caps.set_ground is None and caps.close is None and caps.keep_off is None
    bare = Capabilities.of(object(), object(), object(), object())
    assert bare == Capabilities()


class Block:
    def __init__(self, dt, multirate=None):
        self.dt = dt
        if multirate is not None:
            self.multirate = multirate


def test_a_block_at_another_step_is_refused_unless_multi_rate():
    check_rates(DT, plant=Block(DT), substructure=Block(None), compensator=object())
    check_rates(DT, substructure=Block(4 * DT, multirate=True))
    with pytest.raises(ConfigError, match="the substructure runs at dt = 0.004 s, the loop at dt = 0.001 s"):
        check_rates(DT, substructure=Block(4 * DT, multirate=False))


def executive(**policy):
    pol = exe.ExecutivePolicy(**{"hold_timeout_s": 0.003, "settle_s": 0.002, **policy})
    ex = exe.Executive(pol)
    ex.begin(DT, exe.FreeClock(DT))
    ex.armed()
    ex.started()
    return ex


def test_a_hold_that_outlasts_its_timeout_ramps_out_and_ends_aborted_at_rest():
    ex = executive()
    assert ex.state == exe.RUNNING
    assert ex.decide(exe.HOLD, "tracking-error", "too far", "", 5) == (exe.HOLD, True)
    assert ex.state == exe.HOLDING and (ex.tripped, ex.reason) == ("tracking-error", "too far")
    for k in range(6, 10):                      # 3 samples of hold, the 4th is past the timeout
        ex.ramped(False, k)
    assert ex.state == exe.RAMP_OUT
    ks = [k for k in range(10, 20) if (ex.ramped(True, k), ex.settled(k + 1))[1]]
    assert ex.state == exe.ABORTED and ks == [12]
    assert [t["to"] for t in ex.trail_dicts()] == ["armed", "running", "holding", "ramp-out", "aborted"]
    assert ex.trail_dicts()[-1]["reason"] == "at rest after the trip"


def test_the_operator_abort_and_the_substructure_fault_override_the_interlocks():
    ex = executive()
    ex.abort("stop now")
    assert ex.decide(exe.HOLD, "tracking-error", "too far", "", 3) == (exe.ABORT, True)
    assert ex.state == exe.RAMP_OUT and (ex.tripped, ex.reason) == ("operator", "stop now")
    ex = executive()
    ex.hold()
    assert ex.decide(exe.CONTINUE, "", "", "the client is gone", 3) == (exe.ABORT, True)
    assert ex.tripped == "substructure" and ex.trail_dicts()[-1]["reason"] == "substructure: the client is gone"


def test_a_resume_while_holding_ramps_back_in_over_at_least_0_2_s():
    ex = executive()
    ex.decide(exe.HOLD, "operator", "hold", "", 5)
    ex.resume()
    assert ex.decide(exe.CONTINUE, "", "", "", 6) == (exe.CONTINUE, False) and ex.state == exe.RAMP_IN
    shares = [ex.ramp_in_share()]
    for k in range(7, 207):
        ex.stepped(k)
        shares.append(ex.ramp_in_share())
    last = ex.trail_dicts()[-1]
    assert ex.state == exe.RUNNING and (last["step"], last["from"], last["reason"]) == (207, "ramp-in", "ramped in")
    assert shares[0] == pytest.approx(3 * 0.005**2 - 2 * 0.005**3) and np.all(np.diff(shares[:200]) > 0)


class MissingClock(exe.FreeClock):
    def wait(self, now_ns):
        return 2_000_000, True


def test_the_deadline_watchdog_counts_the_misses_in_a_row():
    ex = exe.Executive(exe.ExecutivePolicy(deadline_misses=3))
    ex.begin(DT, MissingClock(DT))
    ex.armed()
    ex.started()
    for k in range(3):
        assert ex.decide(exe.CONTINUE, "", "", "", k) == (exe.CONTINUE, False)
        assert ex.wait(0) == (2_000_000, True)
    assert ex.decide(exe.CONTINUE, "", "", "", 3) == (exe.HOLD, True) and ex.misses == 3
    assert ex.tripped == "deadline" and ex.reason == "3 consecutive deadlines missed at t = 0.003 s"


@pytest.mark.parametrize("exc,tripped,reason", [
    (InterlockError("the ground motion is gone"), "interlock", "the ground motion is gone"),
    (KeyboardInterrupt(), "operator", "interrupted by the user at t = 0.042 s"),
    (ValueError("bad"), "error", "ValueError: bad at t = 0.042 s")])
def test_a_failure_aborts_the_run_saying_why(exc, tripped, reason):
    ex = executive()
    ex.fail(exc, 42)
    assert ex.state == exe.ABORTED and (ex.tripped, ex.reason) == (tripped, reason)


def test_the_executive_module_keeps_every_name_of_its_pieces():
    """Every public name the executive's pieces define is importable from marths.loop.executive, as before."""
    for piece in ("states", "kernels", "policy", "clock", "shield"):
        for node in ast.parse((LOOP / f"{piece}.py").read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names = [node.name]
            elif isinstance(node, ast.Assign):
                names = [t.id for tg in node.targets for t in ast.walk(tg) if isinstance(t, ast.Name)]
            else:
                names = []
            for name in names:
                if not name.startswith("_"):
                    assert getattr(exe, name) is not None, f"{piece}.{name}"
