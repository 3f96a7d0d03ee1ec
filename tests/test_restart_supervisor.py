"""wander up's restart supervisor (wander.processes.RestartSupervisor),
without processes: a service off the control loop is started again up to
its limit; any other death is said once and fails the stack."""

from wander.processes import MAX_RESTARTS, RestartSupervisor


class Proc:
    def __init__(self, code=None):
        self.returncode = code

    def poll(self):
        return self.returncode


class Stack:
    def __init__(self, **procs):
        self.procs = procs
        self.restarted: list[str] = []

    def restart(self, name: str) -> None:
        self.restarted.append(name)
        self.procs[name] = Proc()


def test_an_optimizer_that_keeps_dying_is_restarted_to_the_limit_then_reported_once():
    said: list[str] = []
    stack = Stack(optimizer=Proc(), admittance=Proc())
    sup = RestartSupervisor(stack, say=said.append)
    for _ in range(MAX_RESTARTS + 3):
        stack.procs["optimizer"].returncode = -9
        sup.check()
    assert stack.restarted == ["optimizer"] * MAX_RESTARTS
    assert sum("restarting it" in s for s in said) == MAX_RESTARTS and f"({MAX_RESTARTS} of {MAX_RESTARTS})" in said[-2]
    assert sum("exited with code -9. The others hold safety" in s for s in said) == 1 and sup.failed


def test_a_control_loop_service_is_never_restarted_behind_the_operators_back():
    said: list[str] = []
    stack = Stack(admittance=Proc(1), optimizer=Proc())
    sup = RestartSupervisor(stack, say=said.append)
    sup.check()
    sup.check()
    assert stack.restarted == [] and sup.failed and len(said) == 1 and "admittance exited with code 1" in said[0]


def test_a_healthy_stack_says_nothing():
    said: list[str] = []
    sup = RestartSupervisor(Stack(admittance=Proc(), recorder=Proc()), say=said.append)
    sup.check()
    assert not said and not sup.failed
