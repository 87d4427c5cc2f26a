"""A :class:`~sim_client.controllers.base.Controller` that learns through the service (§5.6).

Each step ``act`` asks ``POST /decide``; the service's ``explore`` answer (no knowledge, or an
over-general rule to specialise, §4.9) makes the robot try a random action, otherwise it follows
the decided turn. ``observe`` reports the step's experience with its outcome to ``POST /learn``,
so the next ``act`` already uses what was just learned (with ``report_every`` > 1 the
experiences of a few steps travel in one batched request: the same experiences, fewer tree
rebuilds). With ``learning=False`` it is the
navigation-only controller of the evaluation (NavigationMode), which follows an over-general
rule's turn: only a learning robot can specialise the rule.

:class:`EvaluationLearner` is the evaluation's controller: ``run_episode`` reseeds its random
actions with the episode's seed (as the potential field's escapes). The training's
:class:`ServiceLearner` is not reseeded: one exploration stream, seeded once by the training
seed, runs through the whole curriculum.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from clients.models import Decision, Experience, LearnResult, Percept
from sim_client.controllers.base import Observation, Transition
from sim_client.geometry import Pose, wrap_degrees
from sim_client.motion import StepResult
from sim_client.robot import Action
from sim_client.training.agent import Choice, LearningAgent
from sim_client.training.attribution import choice_note

DEFAULT_SPEED = 0.06
"""Forward speed of every step, m/s (6 mm per 0.1 s step; the Khepera's top speed is 0.08)."""


class DecisionService(Protocol):
    """The part of :class:`clients.FDTClient` the learner uses."""

    def decide(self, percept: Percept) -> Decision: ...

    def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]: ...


def motion_start(observation: Observation, applied_turn: float) -> Pose:
    """The pose the forward motion starts from: the observed pose turned in place.

    >>> from sim_client.geometry import Point
    >>> o = Observation((0,) * 6, 0.0, 1.0, Pose(0.1, 0.2, 170.0), Point(1, 1), 0)
    >>> motion_start(o, 20.0)
    Pose(x=0.1, y=0.2, heading=-170.0)
    """
    p = observation.pose
    return Pose(p.x, p.y, wrap_degrees(p.heading + applied_turn))


def step_experience(
    agent: LearningAgent,
    percept: Percept,
    choice: Choice,
    observation: Observation,
    result: StepResult,
    next_observation: Observation,
) -> Experience:
    """The experience of one simulated step, judged from the pose after the in-place turn; its
    action is the turn applied (``result.turn_deg``, clipped to the robot's ``max_turn``)."""
    return agent.experience(
        percept,
        choice,
        before=motion_start(observation, result.turn_deg),
        after=next_observation.pose,
        goal=observation.goal,
        travelled=result.travelled,
        collided=result.contact,
        sensors_after=next_observation.sensors,
        applied_turn=result.turn_deg,
    )


class ServiceLearner:
    """IncrementalLearningMode over HTTP: one robot, one knowledge base."""

    def __init__(
        self,
        service: DecisionService,
        agent: LearningAgent,
        *,
        speed: float = DEFAULT_SPEED,
        report_every: int = 1,
        archive: list[Experience] | None = None,
    ) -> None:
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        if report_every < 1:
            raise ValueError(f"report_every must be >= 1, got {report_every}")
        self.service = service
        self.agent = agent
        self.speed = speed
        self.report_every = report_every
        self._pending: tuple[Percept, Choice] | None = None
        self._unreported: list[Experience] = []
        self.archive = archive
        """When given, every reported experience that grew a tree (``learned``) is also appended
        here, so a replay into a fresh knowledge base rebuilds the same trees."""

    @property
    def learning(self) -> bool:
        return self.agent.learning

    def reset(self) -> None:
        self.flush()
        self.agent.start_episode()
        self._pending = None

    def flush(self) -> None:
        """Report the experiences not yet sent (one batched ``POST /learn``)."""
        batch, self._unreported = self._unreported, []
        if batch:
            results = self.service.learn_many(batch)
            for result in results:
                self.agent.learned(result)
            if self.archive is not None:
                self.archive.extend(e for e, r in zip(batch, results, strict=True) if r.learned)

    def act(self, observation: Observation) -> Action:
        percept = self.agent.percept(observation.sensors, observation.pose, observation.goal)
        decision = self.service.decide(percept)
        choice = self.agent.choose(decision, observation.sensors)
        self._pending = (percept, choice)
        return Action(choice.turn, self.speed, world=decision.world, note=choice_note(choice))

    def observe(self, transition: Transition) -> None:
        if self._pending is None:
            raise RuntimeError("observe() called before act()")
        percept, choice = self._pending
        self._pending = None
        if not self.agent.learning:
            return
        experience = step_experience(
            self.agent,
            percept,
            choice,
            transition.observation,
            transition.result,
            transition.next_observation,
        )
        self._unreported.append(experience)
        if len(self._unreported) >= self.report_every or transition.done:
            self.flush()


class EvaluationLearner(ServiceLearner):
    """A :class:`ServiceLearner` whose random actions follow the episode's seed: the controller
    of the evaluation runs (§7.12).

    :func:`sim_client.episode.run_episode` calls :meth:`reseed` with the episode's seed before
    :meth:`reset` (the ``Seeded`` hook, as for the potential field's escapes), so the random
    actions taken where the service answers ``explore`` are those of that seed. Until
    2026-12-16 every evaluation agent was seeded 0 and never reseeded, so every evaluation seed
    drew the random actions of seed 0.
    """

    def reseed(self, seed: int) -> None:
        """Draw the next episode's random actions from ``seed`` (called before ``reset()``)."""
        self.agent.explorer.reseed(seed)
