"""The simulation clock: the seconds the progress bar shows and run.json stores (tdlab.executors.clock)."""

from tdlab.executors.clock import SimulationClock


def test_compile_seconds_are_not_simulation():
    compiled = [0.0]
    clock = SimulationClock()
    clock.start(100.0)
    clock.not_counting(lambda: compiled[0])
    assert clock.seconds(103.0) == 3.0
    compiled[0] = 2.5  # a kernel group compiled (its seconds are the log's total so far)
    assert clock.seconds(110.0) == 7.5
    compiled[0] = 4.0  # a second group, later in the run
    assert clock.seconds(120.0) == 16.0


def test_a_held_start_is_not_simulation_and_only_the_first_release_counts():
    clock = SimulationClock()
    clock.start(0.0)
    clock.hold(1.0)  # Ray: from here until the first shard simulates
    assert clock.held and clock.seconds(5.0) == 1.0
    clock.release(at=6.0)
    clock.release(at=8.0)  # a later shard's start changes nothing
    assert not clock.held and clock.held_seconds(20.0) == 5.0
    assert clock.seconds(10.0) == 5.0


def test_a_clock_never_started_reads_zero():
    assert SimulationClock().seconds() == 0.0


def test_a_run_with_two_kernels_counts_neither_compile_and_its_clock_never_steps_back():
    """The clock the progress bar reads: compile seconds left out as each kernel group compiles, then run.json's."""
    from tdlab.api import execute, prepare

    from conftest import tiny_linear_study

    study = tiny_linear_study(episodes=20, seeds=2, grid={},
                              cases=[{"env.id": "CartPole-v1"}, {"env.id": "MountainCar-v0"}])
    prepared = prepare(study)
    clock = SimulationClock()
    readings = []
    results = execute(prepared, lambda episodes, steps: readings.append(clock.seconds()), clock=clock)
    run = results.run
    assert readings and readings == sorted(readings)  # no jump back when the second kernel has compiled
    assert readings[-1] <= run["simulation_seconds"]
    # Locally, the wall time is the simulation and the compiling (of both kernels), nothing else left out.
    assert abs(run["simulation_seconds"] + run["compile_seconds"] - run["seconds"]) < 1e-3
    assert len({a.study.env.id for a in prepared.agents}) == 2
