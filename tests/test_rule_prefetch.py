"""The recommended rule's search, started ahead: the joint rate ceiling, the memoised solves it replays, and the
worker process that runs the target-free part before the search is handed over (issue #16)."""

from __future__ import annotations

import math
import os
import random
import time
from pathlib import Path

import pytest

from certgen.bounds import petc
from certgen.pipeline import background, rules

ROOT = Path(__file__).resolve().parent.parent


class _Threshold:
    """A RuleLmi whose step is feasible iff a <= t (a monotone oracle); the solution is the rate itself."""

    def __init__(self, t: float) -> None:
        self.t, self.solves, self.failed = t, 0, 0

    def solve(self, a: float, mu: float) -> float | None:
        self.solves += 1
        return a if a <= self.t else None


@pytest.mark.parametrize("seed", range(40))
def test_joint_ceiling_is_the_minimum_of_the_per_mode_ceilings(seed: int) -> None:
    """On monotone oracles the joint search returns exactly min_p of the per-mode searches' answers (the same grid
    point, compared with ==), in no more solves than the per-mode searches together."""
    rng = random.Random(seed)
    n = rng.randint(2, 4)
    # thresholds from below the first grid step to past the doubling's end (1e3), equal ones included
    ts = [rng.choice([0.01, 0.3, 0.5, 0.7, 1.0, 2.5, 7.0, 600.0, 5e3, rng.uniform(0, 20)]) for _ in range(n)]
    steps = rng.randint(1, 5)
    singles = [_Threshold(t) for t in ts]
    per_mode = [petc._single_ceiling(o, o.solve(0.0, 1.0), steps) for o in singles]
    joint = [_Threshold(t) for t in ts]
    for o in joint:
        o.solve(0.0, 1.0)
    got = petc._joint_ceiling(joint, steps)
    assert got == min(per_mode)
    assert sum(o.solves for o in joint) <= sum(o.solves for o in singles)


def _count_solves(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    n = [0]
    orig = petc.solve_status

    def counted(*args: object, **kw: object) -> str:
        n[0] += 1
        return orig(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(petc, "solve_status", counted)
    return n


class _StopAfter:
    """A stop event that is set once it has been asked ``k`` times (the prefetch asks before each solve)."""

    def __init__(self, k: int) -> None:
        self.k = k

    def is_set(self) -> bool:
        self.k -= 1
        return self.k < 0


def test_a_prefetched_search_gives_the_same_rule_with_fewer_solves(monkeypatch: pytest.MonkeyPatch) -> None:
    """The search after a prefetch stopped part-way (after 5 solves) returns the very rule of a search from
    scratch (every field, compared as JSON), and solves only what the prefetch did not."""
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    loaded = load_spec(ROOT / "tests" / "assets" / "loops" / "mass_spring_damper_sampled.yaml")
    model = build_model(loaded.spec)
    n = _count_solves(monkeypatch)
    rules._MEMO.clear()
    rules._SHARED.clear()
    fresh, note = rules.recommended_rule(model, 1.0, None, None, 1.0)
    fresh_solves = n[0]
    assert fresh, note  # a rule is certified on this loop, so the comparison below compares numbers

    rules._MEMO.clear()
    rules._SHARED.clear()
    n[0] = 0
    monkeypatch.setattr(background, "_STOP", _StopAfter(5))
    rules._prefetch_task(loaded.spec)
    assert n[0] == 5  # it stopped where it was told to
    n[0] = 0
    again, note2 = rules.recommended_rule(model, 1.0, None, None, 1.0)
    assert note2 == note
    assert [r.model_dump_json() for r in again] == [r.model_dump_json() for r in fresh]
    assert n[0] == fresh_solves - 5


def test_memoised_solutions_are_read_only() -> None:
    """A replayed step hands out the arrays of the first solve, so nobody may change them in place."""
    from certgen.model.core import build_model
    from certgen.spec.load import load_spec

    loaded = load_spec(ROOT / "tests" / "assets" / "loops" / "mass_spring_damper_sampled.yaml")
    modes = petc.petc_modes(build_model(loaded.spec), regional=True)
    assert not isinstance(modes, str)
    lm = petc.PetcLmis(modes, 2).get([0], False, petc.PetcRule(0.1, (0.0,), (0.0,)))
    got = lm.solve(0.0, 1.0)
    assert got is not None and lm.solve(0.0, 1.0) is got
    with pytest.raises(ValueError):
        got[0][0][0][0, 0] = 1.0


def _spin(limit: float) -> int:
    """A warm-up that runs until the task proper is handed over (or ``limit`` seconds pass)."""
    end = time.monotonic() + limit
    while not background.stop_requested() and time.monotonic() < end:
        time.sleep(0.01)
    return os.getpid()


def _pid(_: object) -> tuple[int, bool]:
    return os.getpid(), background.stop_requested()


@pytest.mark.skipif(background.cores() < 2, reason="a Worker starts only with two cores or more")
def test_a_worker_runs_the_task_after_stopping_its_warm_up(monkeypatch: pytest.MonkeyPatch) -> None:
    """The task handed to a Worker runs in its (other) process, right after the warm-up saw the stop event: a
    warm-up that would spin for a minute does not delay it."""
    monkeypatch.delenv(background.PARALLEL_ENV, raising=False)
    w = background.Worker(_spin, 60.0, True)
    start = time.monotonic()
    task = background.Background(_pid, None, True, w)
    pid, stopped = task.result(lambda: (os.getpid(), False))
    assert pid != os.getpid() and stopped
    assert time.monotonic() - start < 30.0
    assert w.take() is None  # the pool went to the task
    w.cancel()


def test_without_parallel_a_worker_starts_nothing_and_the_task_runs_here(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(background.PARALLEL_ENV, "0")
    w = background.Worker(_spin, 60.0, True)
    assert w.take() is None
    task = background.Background(_pid, None, True, w)
    assert task.result(lambda: (os.getpid(), math.nan))[0] == os.getpid()
