"""The cross-core latency probe the benchmark sittings take before each run (machine/latency.hpp)."""
import math
import os

import pytest

from seepdem import _core

CPUS = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


@pytest.mark.skipif(len(CPUS) < 2, reason="needs two CPUs")
def test_latency_between_two_cpus_is_a_plausible_time_and_the_mask_comes_back():
    before = os.sched_getaffinity(0)
    ns = _core.core_latency_ns(CPUS[0], CPUS[1], 2000)
    # a cache line between two cores takes tens to hundreds of ns; a vCPU the host
    # deschedules can stretch a round trip, never to below a nanosecond
    assert math.isfinite(ns) and 1.0 < ns < 1e6
    assert os.sched_getaffinity(0) == before


def test_bad_arguments_name_what_is_wrong():
    cpu = CPUS[0] if CPUS else 0
    with pytest.raises(ValueError, match="need two CPUs"):
        _core.core_latency_ns(cpu, cpu, 10)
    with pytest.raises(ValueError, match="rounds = 0"):
        _core.core_latency_ns(0, 1, 0)
    if CPUS:
        outside = max(CPUS) + 1
        with pytest.raises(ValueError, match=f"cpu {outside} is not one this process may use"):
            _core.core_latency_ns(cpu, outside, 10)
