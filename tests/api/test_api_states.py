"""The mission state machine: every allowed action, and a clear refusal of the rest."""

from __future__ import annotations

import pytest

from server.missions.states import (
    ACTIONS,
    FINAL,
    TRANSITIONS,
    IllegalTransitionError,
    MissionStatus,
    check_action,
    check_transition,
)

S = MissionStatus
ALLOWED = {
    (S.CREATED, "start"): S.RUNNING,
    (S.CREATED, "stop"): S.STOPPING,
    (S.RUNNING, "pause"): S.PAUSED,
    (S.RUNNING, "stop"): S.STOPPING,
    (S.PAUSED, "resume"): S.RUNNING,
    (S.PAUSED, "stop"): S.STOPPING,
}


@pytest.mark.parametrize("state", list(S))
@pytest.mark.parametrize("action", list(ACTIONS))
def test_actions(state, action):
    if (state, action) in ALLOWED:
        assert check_action(state.value, action) is ALLOWED[(state, action)]
    else:
        with pytest.raises(IllegalTransitionError, match=f"cannot {action}.*{state.value}"):
            check_action(state.value, action)


def test_final_states_are_final_and_transitions_are_checked():
    for state in FINAL:
        assert not TRANSITIONS[state]
    assert check_transition("running", S.COMPLETED) is S.COMPLETED
    assert check_transition("paused", S.COMPLETED) is S.COMPLETED  # a panorama in flight
    with pytest.raises(IllegalTransitionError, match="completed: cannot go to running"):
        check_transition("completed", S.RUNNING)
    with pytest.raises(IllegalTransitionError, match="unknown action"):
        check_action("created", "explode")
