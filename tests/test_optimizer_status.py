"""The optimizer's session_status is read whole. It answers on its own input
thread while an answer is applied on another's; read without the lock, a
state could say the comparison still open while its trials were already the
next one's. The terminal console then took the set it was running for
discarded and had the person walk it again (seen in `make run`: "the trial
of set B was discarded: set B on the robot ...; running again")."""

import threading

from wander.bus.messages import SessionState
from wander.optimizer.node import OptimizerNode


def _node() -> OptimizerNode:
    node = OptimizerNode.__new__(OptimizerNode)  # no session: only the state's reading is tried
    node.lock, node.tuning, node.seq = threading.Lock(), None, 0
    node.published = SessionState(stamp=1.7e9, seq=7, session_id="s", note="the last state published")
    return node


def test_the_status_is_read_under_the_lock():
    node = _node()
    assert node.status().seq == 1 and node.seq == 1  # fresh, and counted


def test_while_the_lock_is_held_the_status_is_the_last_state_published_at_once():
    node, got = _node(), []
    with node.lock:  # an answer being applied, or a set being put on the robot, on another thread
        reader = threading.Thread(target=lambda: got.append(node.status()), daemon=True)
        reader.start()
        reader.join(5.0)  # well beyond STATUS_WAIT_S: a console's poll must not freeze behind an apply
        assert not reader.is_alive()
    assert got == [node.published] and node.seq == 0  # whole, never a state read half-way
