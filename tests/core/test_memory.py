"""The engine's large arrays in transparent huge pages (cpp/seepdem/memory.hpp)."""
import os
from pathlib import Path

import numpy as np
import pytest

import seepdem
from seepdem import _core

THP = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def thp_mode():
    """The kernel's transparent-huge-page mode (the bracketed word), or None without it."""
    try:
        text = THP.read_text()
    except OSError:
        return None
    return text[text.index("[") + 1:text.index("]")]


def huge_kb_at(address: int) -> int:
    """AnonHugePages [kB] of the mapping of this process that holds `address`."""
    inside = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            lo, hi = (int(v, 16) for v in head.split("-"))
            inside = lo <= address < hi
        elif inside and head == "AnonHugePages:":
            return int(line.split()[1])
    raise AssertionError(f"no mapping holds {address:#x}")


def bed(n: int) -> seepdem.Model:
    rng = np.random.default_rng(3)
    m = seepdem.Model(threads=1)
    m.add_balls(rng.random((n, 3)), np.full(n, 1e-3), density=2600.0)
    return m


@pytest.fixture
def restore_switch():
    before = _core.huge_pages()
    yield
    _core.set_huge_pages(before)


def test_the_switch_is_on_by_default_and_follows_the_environment(restore_switch):
    assert _core.huge_pages() is (os.environ.get("SEEPDEM_HUGE_PAGES", "1") != "0")
    _core.set_huge_pages(False)
    assert _core.huge_pages() is False
    _core.set_huge_pages(True)
    assert _core.huge_pages() is True


@pytest.mark.skipif(thp_mode() not in ("madvise", "always"), reason="the kernel gives no huge pages on request")
def test_a_large_bed_keeps_its_arrays_in_huge_pages_and_only_when_asked(restore_switch):
    # 400,000 balls: each (N, 3) array is 9.6 MB, so it holds at least three whole 2 MB pages.
    # Asked, the positions' and velocities' mappings hold huge pages; not asked, and in
    # "madvise" mode, none.  Either way the values are the same.
    n = 400_000
    runs = {}
    for on in (True, False):
        _core.set_huge_pages(on)
        m = bed(n)
        m.balls.velocity[:] = 1e-3
        huge = [huge_kb_at(a.__array_interface__["data"][0]) for a in (m.balls.position, m.balls.velocity)]
        runs[on] = (huge, np.array(m.balls.position), np.array(m.balls.velocity))
        del m
    assert min(runs[True][0]) >= 2048, runs[True][0]
    if thp_mode() == "madvise":
        assert max(runs[False][0]) == 0, runs[False][0]
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    np.testing.assert_array_equal(runs[True][2], runs[False][2])
