"""The loop's statistics in bounded memory: streaming summaries against numpy's exact
percentiles, the recent lists cut as they grow, and the JSON figures of a long run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vplnet.live import LoopStats
from vplnet.live._stats import QUANTILE_REL_ERROR, RECENT, RECENT_GRASPS, STAGES, StreamingSummary


def _reference_latencies(n=60_000, seed=0):
    """Frame-to-command latencies in ns as a loop sees them: most around 2 ms (log-normal),
    a slow mode around 9 ms (a busy core), and rare spikes of 40-200 ms."""
    rng = np.random.default_rng(seed)
    fast = rng.lognormal(np.log(2.0e6), 0.35, n)
    slow = rng.lognormal(np.log(9.0e6), 0.25, n)
    spikes = rng.uniform(40e6, 200e6, n)
    u = rng.random(n)
    x = np.where(u < 0.85, fast, np.where(u < 0.995, slow, spikes))
    return np.round(x).astype(np.int64)


@pytest.fixture(scope="module")
def summarised():
    x = _reference_latencies()
    s = StreamingSummary()
    for v in x.tolist():
        s.add(v)
    return x, s


@pytest.mark.parametrize("q", [0, 1, 10, 25, 50, 75, 90, 99, 99.9, 100])
def test_quantiles_are_within_the_stated_error_of_numpys(summarised, q):
    x, s = summarised
    exact = float(np.percentile(x, q))
    assert abs(s.quantile(q) - exact) <= QUANTILE_REL_ERROR * exact
    assert s.count == len(x) and s.mean == pytest.approx(float(x.mean()), rel=1e-12)
    assert (s.min, s.max) == (float(x.min()), float(x.max()))
    if q in (0, 100):
        assert s.quantile(q) == exact  # the ends are exact (clamped to min / max)


def test_the_error_bound_is_tight_and_holds_for_each_single_value():
    # one value alone: its stand-in is off by at most the bound (and, across a bin, by
    # almost exactly the bound at its edges), so the bound is not a loose one
    errors = []
    for v in np.geomspace(1.0, 1e12, 2001):
        s = StreamingSummary()
        s.add(v)
        s.add(v * 1e-30 + 1e30)  # a far larger one: the median is no longer clamped to v
        s.add(0.0)
        errors.append(abs(s.median() - v) / v)
    assert max(errors) <= QUANTILE_REL_ERROR * (1 + 1e-9)
    assert max(errors) > 0.9 * QUANTILE_REL_ERROR


def test_values_of_both_signs_zero_and_non_finite():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(0, 50e6, 5000), np.zeros(300)])  # frame ages, skewed clock
    s = StreamingSummary()
    for v in x.tolist() + [float("nan"), float("inf")]:
        s.add(v)
    assert s.count == len(x)
    for q in (5, 30, 50, 70, 95):
        exact = float(np.percentile(x, q))
        assert abs(s.quantile(q) - exact) <= QUANTILE_REL_ERROR * np.abs(x).max()
        # within the bound of the magnitudes near it
        assert abs(s.quantile(q) - exact) <= QUANTILE_REL_ERROR * abs(exact) + 1e-6 or \
            abs(exact) < 1e-3
    assert np.isnan(StreamingSummary().median()) and StreamingSummary().max is None
    with pytest.raises(ValueError, match=r"rel_error=0\.7; expected a number in \(0, 0\.5\)"):
        StreamingSummary(0.7)


def test_memory_stays_bounded_whatever_the_count():
    s = StreamingSummary()
    for v in np.geomspace(1, 1e16, 200_000).tolist():  # every bin and past the last
        s.add(v)
    bins = len(s._pos)
    assert bins <= s._top + 1 < 3400
    for v in np.geomspace(1, 1e16, 50_000).tolist():
        s.add(v)
    assert len(s._pos) == bins and s.max == 1e16


def test_loop_stats_keep_the_recent_values_and_summarise_all_of_them():
    x = _reference_latencies(20_000, seed=2)
    stats = LoopStats()
    for v in x.tolist():
        stats.add_latency({k: v for k in STAGES})
        stats.add_frame_age(v)
    for k in STAGES:
        assert RECENT <= len(stats.latency_ns[k]) < 2 * RECENT
        assert stats.latency_ns[k] == x[-len(stats.latency_ns[k]):].tolist()  # the last ones
        assert stats.latency[k].count == len(x)
    assert RECENT <= len(stats.frame_age_ns) < 2 * RECENT
    d = stats.to_dict()
    for key, q in (("latency_ms_median", 50), ("latency_ms_p90", 90)):
        exact = np.percentile(x, q) / 1e6
        assert d[key]["total"] == pytest.approx(exact, rel=QUANTILE_REL_ERROR)
        assert d[key]["total"] != np.percentile(stats.latency_ns["total"], q) / 1e6
    assert d["latency_ms_mean"]["command"] == pytest.approx(x.mean() / 1e6, rel=1e-12)
    assert d["latency_ms_max"]["command"] == x.max() / 1e6
    assert d["frame_age_ms_median"] == pytest.approx(np.median(x) / 1e6,
                                                     rel=QUANTILE_REL_ERROR)
    assert stats.frame_age_ms(90) == pytest.approx(np.percentile(x, 90) / 1e6,
                                                   rel=QUANTILE_REL_ERROR)
    json.dumps(d)  # plain JSON values


def test_short_runs_are_exact():
    x = _reference_latencies(2 * RECENT - 1, seed=3)
    stats = LoopStats()
    for v in x.tolist():
        stats.add_latency({"total": v})
    assert len(stats.latency_ns["total"]) == len(x)
    assert stats.latency_ms("total") == np.median(x) / 1e6  # exact, not the summary's
    assert stats.latency_ms("total", 90) == np.percentile(x, 90) / 1e6


def test_judgements_keep_the_last_grasps():
    stats = LoopStats()
    for i in range(3 * RECENT_GRASPS):
        stats.add_judgement("stable" if i % 2 else "unstable", f"part{i}")
    assert RECENT_GRASPS <= len(stats.objects) < 2 * RECENT_GRASPS
    assert stats.objects[-1] == f"part{3 * RECENT_GRASPS - 1}"
    assert len(stats.stabilities) == len(stats.objects)


def test_a_long_run_of_stats_takes_no_more_memory():
    """The same latencies again and again: the recent lists stay under twice their size and
    the summaries use no new bin (the old lists held every frame's value)."""
    stats = LoopStats()
    x = _reference_latencies(10_000, seed=4).tolist()
    for v in x:
        stats.add_latency({k: v for k in STAGES})
    bins = [len(s._pos) for s in stats.latency.values()]
    for _ in range(3):
        for v in x:
            stats.add_latency({k: v for k in STAGES})
            assert len(stats.latency_ns["total"]) < 2 * RECENT
    assert [len(s._pos) for s in stats.latency.values()] == bins
    assert stats.latency["total"].count == 4 * len(x)
