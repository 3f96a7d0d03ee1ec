"""The optimizer's session_status is read whole. It answers on its own input
thread while an answer is applied on another's; read without the lock, a
state could say the comparison still open while its trials were already the
next one's. The terminal console then took the set it was running for
discarded and had the person walk it again (seen in `make run`: "the trial
of set B was discarded: set B on the robot ...; running again")."""

import threading

from wander.optimizer.node import OptimizerNode


def test_the_status_waits_for_an_answer_being_applied():
    node = OptimizerNode.__new__(OptimizerNode)  # no session: only the state's reading is tried
    node.lock, node.tuning, node.seq = threading.Lock(), None, 0
    got = []
    with node.lock:  # an answer being applied on another thread
        reader = threading.Thread(target=lambda: got.append(node.status()), daemon=True)
        reader.start()
        reader.join(0.3)
        assert reader.is_alive() and not got  # it waits
    reader.join(10.0)
    assert len(got) == 1 and got[0].seq == 1
