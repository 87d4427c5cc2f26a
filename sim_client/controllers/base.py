"""What a controller sees and does: :class:`Observation`, :class:`Transition`, :class:`Controller`.

A controller is anything with ``act(observation) -> Action``. Three optional hooks, called by the
episode runner when present: ``reseed(seed)`` with the episode's seed and then ``reset()`` before
an episode (a controller with randomness of its own draws it from the episode's seed, as the
sensor noise does), and ``observe(transition)`` after every step (learning controllers report the
experience there).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from sim_client.geometry import Point, Pose
from sim_client.motion import StepResult
from sim_client.robot import Action


@dataclass(frozen=True)
class Observation:
    """The robot's percept at one step (§7.2): what a real Khepera program could know.

    ``sensors``: six IR readings, S0 leftmost, larger = closer. ``pose`` is the dead-reckoning
    estimate, and ``goal_angle`` / ``goal_distance`` are computed from it (eq 4.7-4.8).
    """

    sensors: tuple[int, ...]
    goal_angle: float
    goal_distance: float
    pose: Pose
    goal: Point
    step: int
    in_contact: bool = False

    def percept(self) -> dict[str, Any]:
        """The percept as the service's JSON (docs/architecture.md §4).

        >>> Observation((0, 1, 2, 3, 4, 5), 30.0, 1.0, Pose(0, 0, 0), Point(1, 1), 0).percept()
        {'sensors': [0, 1, 2, 3, 4, 5], 'goal_angle': 30.0}
        """
        return {"sensors": list(self.sensors), "goal_angle": self.goal_angle}


@dataclass(frozen=True)
class Transition:
    """One step as a learning controller sees it: before, action, result, after."""

    observation: Observation
    action: Action
    result: StepResult
    next_observation: Observation
    reached: bool
    done: bool
    world: int


@runtime_checkable
class Controller(Protocol):
    """Maps an observation to an action."""

    def act(self, observation: Observation) -> Action:
        """The action for this observation."""
        ...


@runtime_checkable
class Resettable(Protocol):
    """A controller with per-episode state."""

    def reset(self) -> None:
        """Forget the previous episode."""
        ...


@runtime_checkable
class Seeded(Protocol):
    """A controller with randomness of its own drawn from the episode's seed (the potential
    field's escapes, the evaluation's learned trees' random actions,
    :class:`sim_client.training.learner.EvaluationLearner`; the training's ``ServiceLearner``
    is not one: its exploration runs on from the training seed across the curriculum)."""

    def reseed(self, seed: int) -> None:
        """Draw the next episode's randomness from ``seed`` (called before ``reset()``)."""
        ...


@runtime_checkable
class Observing(Protocol):
    """A controller that wants every transition (a learning controller)."""

    def observe(self, transition: Transition) -> None:
        """Called once after every step."""
        ...
