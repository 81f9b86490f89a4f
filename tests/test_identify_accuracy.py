"""The must-hold of identification: runs of the simulated rig with known parameters.

Ten seeds draw mu in [0.25, 0.55], M0 within 20 % and k within 30 % of Table 3 (rigs whose
motor can turn the wheel over: the others never slide, see test_identify_flags); each rig runs
the identification profile (ident-line.toml in half the time) on the simulated device in
lockstep, with its encoder quantisation and the ground-truth pose plus 0.5 mm of noise. The runs
are recorded and fitted once per session, two at a time.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest
from identify_runs import SeedOutcome, record_and_fit

SEEDS = range(10)
TOLERANCE = {"mu": 0.02, "M0_n_m": 0.03, "k_n_m_s": 0.05}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> list[SeedOutcome]:
    d = str(tmp_path_factory.mktemp("seeds"))
    with ProcessPoolExecutor(2) as pool:
        return list(pool.map(record_and_fit, SEEDS, [d] * len(SEEDS)))


def test_every_seed_is_fitted_and_explained(outcomes: list[SeedOutcome]) -> None:
    for o in outcomes:
        assert o.error is None, (o.seed, o.error)
        assert o.problems == [], (o.seed, o.problems)
        for name, (_v, _lo, _hi, status) in o.estimates.items():
            assert status == "fitted", (o.seed, name, status)


@pytest.mark.parametrize("name", sorted(TOLERANCE))
def test_estimates_within_tolerance(outcomes: list[SeedOutcome], name: str) -> None:
    for o in outcomes:
        value = o.estimates[name][0]
        true = getattr(o.rig, name)
        assert abs(value / true - 1.0) < TOLERANCE[name], (o.seed, name, value, true)


@pytest.mark.parametrize("name", sorted(TOLERANCE))
def test_interval_holds_the_truth_in_nine_of_ten(outcomes: list[SeedOutcome], name: str) -> None:
    inside = 0
    for o in outcomes:
        _v, low, high, _s = o.estimates[name]
        assert low < high
        inside += low <= getattr(o.rig, name) <= high
    assert inside >= 9, [(o.seed, o.estimates[name], getattr(o.rig, name)) for o in outcomes]


def test_intervals_are_not_padded(outcomes: list[SeedOutcome]) -> None:
    # an interval so wide that it always holds the truth would pass the test above: no
    for o in outcomes:
        for name, tol in TOLERANCE.items():
            _v, low, high, _s = o.estimates[name]
            assert high - low < 0.5 * tol * getattr(o.rig, name), (o.seed, name, low, high)


def test_seeds_draw_distinct_rigs(outcomes: list[SeedOutcome]) -> None:
    assert [o.seed for o in outcomes] == list(SEEDS)
    assert len({o.rig for o in outcomes}) == len(SEEDS)
    mus = [o.rig.mu for o in outcomes]
    assert min(mus) < 0.3 and max(mus) > 0.45  # the range is covered, not one corner
