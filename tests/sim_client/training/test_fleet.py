"""The fleet: several robots, one knowledge base, one curriculum."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from sim_client.training.curriculum import Stage
from sim_client.training.fleet import train_fleet
from sim_client.training.trainer import TrainingPlan


def test_robots_share_one_curriculum_and_knowledge_base(async_fake_service: Any) -> None:
    service = async_fake_service(knows_after=10)
    stages = (
        Stage("empty", 0, ("empty",), min_runs=1, max_runs=4, streak=1),
        Stage("sparse", 1, ("sparse",), min_runs=1, max_runs=2, streak=1),
    )
    plan = TrainingPlan(stages, seed=3, max_steps=80, report_every=5)
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy"))
    assert result.robots == 3
    assert result.total_runs <= 6 + 3 * 2  # limits, plus runs already under way
    assert sum(result.stage_runs.values()) == result.total_runs
    assert len({r.robot_id for r in result.runs}) > 1
    experiences = service.sync.experiences
    assert len(experiences) == sum(r.steps for r in result.runs)
    assert len({e.idempotency_key for e in experiences}) == len(experiences)


def test_a_fleet_needs_robots(async_fake_service: Any) -> None:
    plan = TrainingPlan((Stage("empty", 0, ("empty",)),))
    with pytest.raises(ValueError, match="robots"):
        asyncio.run(train_fleet(async_fake_service(), plan, robots=0, kb="k", mode="fuzzy"))


class WorldsTogether:
    """The fake service, whose first ``GET /worlds`` after a run answers only once every robot
    waits on it: the robots finish their first runs at the same time."""

    def __init__(self, service: Any, robots: int) -> None:
        self.service, self.robots = service, robots
        self.waiting: list[asyncio.Future[None]] = []
        self.held = 0
        self.running = False

    async def decide(self, percept: Any) -> Any:
        self.running = True
        return await self.service.decide(percept)

    async def learn_many(self, experiences: Any) -> Any:
        return await self.service.learn_many(experiences)

    async def worlds(self) -> Any:
        if self.running and self.held < self.robots:
            self.held += 1
            if self.held < self.robots:
                future = asyncio.get_running_loop().create_future()
                self.waiting.append(future)
                await future
            else:
                for future in self.waiting:
                    future.set_result(None)
        return await self.service.worlds()


def test_robots_finishing_together_get_their_own_run_numbers(async_fake_service: Any) -> None:
    """The numbers were taken before ``await service.worlds()``: two robots finishing at once
    were both run 1 (the quick demo's results.json had fleet runs 1, 1)."""
    stages = (Stage("empty", 0, ("empty",), min_runs=4, max_runs=4, streak=4),)
    plan = TrainingPlan(stages, seed=3, max_steps=20, report_every=5)
    service = WorldsTogether(async_fake_service(knows_after=10), robots=3)
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy"))
    assert service.held == 3  # three runs ended together
    assert [r.run for r in result.runs] == [1, 2, 3, 4]


def test_a_fleet_run_does_not_count_the_other_robots_examples(async_fake_service: Any) -> None:
    """Each robot's growth of a world's count between its own ``/learn`` answers holds what
    the other robots added meanwhile: summed over the runs, the fleet's w0 came to 1415
    examples against the 1001 it held. Such runs record no ``added_worlds``; the stage table
    then counts the growth of ``examples`` over each run, which sums to what the worlds hold."""
    stages = (
        Stage("empty", 0, ("empty",), min_runs=3, max_runs=3, streak=3),
        Stage("sparse", 1, ("sparse",), min_runs=3, max_runs=3, streak=3),
    )
    plan = TrainingPlan(stages, seed=3, max_steps=60, report_every=5)
    service = async_fake_service(knows_after=10_000)  # explores throughout: learns every run
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy"))
    held = service.sync.examples
    assert sum(held) > 0
    for w in range(5):
        assert sum(result.examples_added(s.name, w) for s in stages) == held[w], w
    assert any(r.added_worlds is None for r in result.runs)


def test_a_single_robot_fleet_keeps_its_runs_own_additions(async_fake_service: Any) -> None:
    stages = (Stage("empty", 0, ("empty",), min_runs=2, max_runs=2, streak=2),)
    plan = TrainingPlan(stages, seed=3, max_steps=60, report_every=5)
    service = async_fake_service(knows_after=10_000)
    result = asyncio.run(train_fleet(service, plan, robots=1, kb="fake", mode="fuzzy"))
    assert all(r.added_worlds is not None for r in result.runs)
    assert sum(sum(r.added_worlds.values()) for r in result.runs if r.added_worlds) == sum(
        service.sync.examples
    )


def test_robots_starting_together_take_the_stage_arenas_in_turn(async_fake_service: Any) -> None:
    """The arena was the stage's next by runs *finished*: robots starting together all ran
    the first arena, and a two-arena stage of two runs never saw its second."""
    stages = (Stage("mixed", 1, ("empty", "sparse"), min_runs=2, max_runs=2, streak=2),)
    plan = TrainingPlan(stages, seed=3, max_steps=20, report_every=5)
    service = async_fake_service(knows_after=10)
    result = asyncio.run(train_fleet(service, plan, robots=2, kb="fake", mode="fuzzy"))
    assert sorted(r.arena for r in result.runs) == ["empty", "sparse"]


class FailingRobot:
    """The fake service, whose decisions for robot ``fleet-1`` fail after a few steps; it
    counts the calls made after the fleet has returned."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.calls = 0
        self.closed = False
        self.after_close = 0

    async def _call(self) -> None:
        self.calls += 1
        self.after_close += self.closed
        await asyncio.sleep(0.001)

    async def decide(self, percept: Any) -> Any:
        await self._call()
        if percept.robot_id.startswith("fleet-1-") and self.calls > 30:
            raise ConnectionError("robot 1 lost the service")
        return await self.service.decide(percept)

    async def learn_many(self, experiences: Any) -> Any:
        await self._call()
        return await self.service.learn_many(experiences)

    async def worlds(self) -> Any:
        return await self.service.worlds()


def test_one_robots_failure_stops_the_others_and_is_raised_as_it_is(
    async_fake_service: Any,
) -> None:
    """``asyncio.gather`` raised the first failure but left the other robots running: they
    went on deciding and learning in the knowledge base after ``train_fleet`` had failed
    (the demo then closed their client under them)."""
    stages = (Stage("empty", 0, ("empty",), min_runs=6, max_runs=6, streak=1),)
    plan = TrainingPlan(stages, seed=3, max_steps=200)
    service = FailingRobot(async_fake_service(knows_after=10))

    async def go() -> None:
        try:
            await train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy")
        finally:
            service.closed = True
            await asyncio.sleep(0.1)  # what the other robots would still do

    with pytest.raises(ConnectionError, match="robot 1"):
        asyncio.run(go())
    assert service.after_close == 0


class WorldsOutOfOrder:
    """The fake service, whose every third ``GET /worlds`` answers with what it held two calls
    before: an answer older than one the fleet has had already, as when robots poll at once
    and the answers come back out of order."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.taken: list[Any] = []
        self.older = 0
        """Answers older than one given before them."""

    async def decide(self, percept: Any) -> Any:
        return await self.service.decide(percept)

    async def learn_many(self, experiences: Any) -> Any:
        return await self.service.learn_many(experiences)

    async def worlds(self) -> Any:
        self.taken.append(await self.service.worlds())
        if len(self.taken) % 3:
            return self.taken[-1]
        answer = self.taken[-3]
        self.older += sum(w.examples for w in answer.worlds) < sum(
            w.examples for w in self.taken[-2].worlds
        )
        return answer


def test_answers_out_of_order_count_no_example_twice(async_fake_service: Any) -> None:
    """A run's ``examples`` were the answer its robot got: an older one recorded after a newer
    made them go down, and the stage table's growth counted the examples in between again."""
    stages = (
        Stage("empty", 0, ("empty",), min_runs=4, max_runs=4, streak=4),
        Stage("sparse", 1, ("sparse",), min_runs=4, max_runs=4, streak=4),
    )
    plan = TrainingPlan(stages, seed=3, max_steps=60, report_every=5)
    service = WorldsOutOfOrder(async_fake_service(knows_after=10_000))  # learns every run
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy"))
    assert service.older > 0
    held = service.service.sync.examples
    assert any(r.added_worlds is None for r in result.runs)  # the growth of examples counts
    for w in range(5):
        assert sum(result.examples_added(s.name, w) for s in stages) == held[w], w
        assert result.examples_per_world()[w] == held[w], w
        counts = [r.examples.get(w, 0) for r in result.runs]
        assert counts == sorted(counts), w


class LaggingReplica:
    """The fake service behind a replica that answers ``GET /worlds`` with what it held
    ``lag`` calls before (the first answers: what it held at the first), as a worker or
    replica not yet caught up does; ``stale`` says of each answer whether the service held
    more by then, ``learned_by`` how many answers had been given at the last ``/learn``."""

    def __init__(self, service: Any, lag: int) -> None:
        self.service, self.lag = service, lag
        self.taken: list[Any] = []
        self.stale: list[bool] = []
        self.learned_by = 0

    async def decide(self, percept: Any) -> Any:
        return await self.service.decide(percept)

    async def learn_many(self, experiences: Any) -> Any:
        self.learned_by = len(self.taken)
        return await self.service.learn_many(experiences)

    async def worlds(self) -> Any:
        self.taken.append(await self.service.worlds())
        answer = self.taken[max(0, len(self.taken) - 1 - self.lag)]
        self.stale.append(answer != self.taken[-1])
        return answer


def test_a_stale_final_answer_leaves_no_world_short(async_fake_service: Any) -> None:
    """The result's worlds were the final ``GET /worlds`` answer as it came: an older
    replica's made the report's "Training examples" row and knowledge table hold fewer
    examples than the stage table counted (246 held and counted, 231 in the row)."""
    stages = (
        Stage("empty", 0, ("empty",), min_runs=3, max_runs=3, streak=3),
        Stage("sparse", 1, ("sparse",), min_runs=3, max_runs=3, streak=3),
    )
    plan = TrainingPlan(stages, seed=3, max_steps=60, report_every=5)
    service = LaggingReplica(async_fake_service(knows_after=10_000), lag=4)
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy"))
    held = service.service.sync.examples
    assert service.stale[service.learned_by]  # the first answer after the robots were done
    for w in range(5):
        assert sum(result.examples_added(s.name, w) for s in stages) == held[w], w
        assert result.examples_per_world()[w] == held[w], w
    assert [(s.world, s.version, s.examples) for s in result.worlds] == [
        (w, n, n) for w, n in enumerate(held)
    ]
    assert not service.stale[-1]  # asked again until caught up
    assert result.notes == []


def test_a_replica_that_never_catches_up_still_counts_every_example(
    async_fake_service: Any,
) -> None:
    """Asked again for ``settle`` s, a replica still behind leaves the rows the robots'
    ``/learn`` counts and the report a note per world saying whose figures are whose."""
    stages = (Stage("empty", 0, ("empty",), min_runs=3, max_runs=3, streak=3),)
    plan = TrainingPlan(stages, seed=3, max_steps=60, report_every=5)
    service = LaggingReplica(async_fake_service(knows_after=10_000), lag=10_000)
    result = asyncio.run(train_fleet(service, plan, robots=3, kb="fake", mode="fuzzy", settle=0.05))
    held = service.service.sync.examples
    assert all(service.stale[1:])
    assert result.examples_per_world() == dict(enumerate(held))
    grown = [w for w in range(5) if held[w]]
    assert grown
    assert [n.split(" at ")[0] for n in result.notes] == [
        f"GET /worlds answered w{w}" for w in grown
    ]
    assert f"its {held[grown[0]]} examples are /learn's" in result.notes[0]
    assert "those of version 0" in result.notes[0]
