"""The mission state machine: explicit transitions; an illegal one raises (409 over HTTP)."""

from __future__ import annotations

from enum import StrEnum


class MissionStatus(StrEnum):
    CREATED = "created"
    RUNNING = "running"
    PAUSED = "paused"
    STOPPING = "stopping"
    STOPPED = "stopped"
    COMPLETED = "completed"
    FAILED = "failed"


S = MissionStatus

TRANSITIONS: dict[MissionStatus, frozenset[MissionStatus]] = {
    S.CREATED: frozenset({S.RUNNING, S.STOPPED, S.FAILED}),
    S.RUNNING: frozenset({S.PAUSED, S.STOPPING, S.COMPLETED, S.FAILED}),
    # A panorama in flight when the operator paused may still fill the budget.
    S.PAUSED: frozenset({S.RUNNING, S.STOPPING, S.COMPLETED, S.FAILED}),
    S.STOPPING: frozenset({S.STOPPED, S.FAILED}),
    S.STOPPED: frozenset(),
    S.COMPLETED: frozenset(),
    S.FAILED: frozenset(),
}

# The operator's verbs and the state each leads to.
ACTIONS: dict[str, tuple[frozenset[MissionStatus], MissionStatus]] = {
    "start": (frozenset({S.CREATED}), S.RUNNING),
    "pause": (frozenset({S.RUNNING}), S.PAUSED),
    "resume": (frozenset({S.PAUSED}), S.RUNNING),
    "stop": (frozenset({S.CREATED, S.RUNNING, S.PAUSED}), S.STOPPING),
}

FINAL = frozenset({S.STOPPED, S.COMPLETED, S.FAILED})


class IllegalTransitionError(Exception):
    """A transition the mission's state does not allow."""


def check_transition(current: str, target: MissionStatus) -> MissionStatus:
    state = MissionStatus(current)
    if target not in TRANSITIONS[state]:
        raise IllegalTransitionError(f"mission is {state.value}: cannot go to {target.value}")
    return target


def check_action(current: str, action: str) -> MissionStatus:
    if action not in ACTIONS:
        raise IllegalTransitionError(f"unknown action {action!r}; use one of {', '.join(ACTIONS)}")
    allowed, target = ACTIONS[action]
    state = MissionStatus(current)
    if state not in allowed:
        names = ", ".join(sorted(s.value for s in allowed))
        raise IllegalTransitionError(
            f"cannot {action} a mission that is {state.value} (needs {names})"
        )
    return target
