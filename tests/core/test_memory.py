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


def mapping_at(address: int) -> dict:
    """The smaps fields of the mapping of this process that holds `address` (VmFlags: a list)."""
    fields, inside = None, False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            if inside:
                break
            lo, hi = (int(v, 16) for v in head.split("-"))
            inside = lo <= address < hi
            fields = {"start": lo, "end": hi} if inside else None
        elif inside:
            key, _, val = line.partition(":")
            fields[key] = val.split() if key == "VmFlags" else int(val.split()[0])
    if fields is None:
        raise AssertionError(f"no mapping holds {address:#x}")
    return fields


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
def test_a_large_bed_asks_for_huge_pages_and_only_when_told(restore_switch):
    # 400,000 balls: each (N, 3) array is 9.6 MB, a mapping of its own that starts on a 2 MB
    # boundary.  Asked, the mappings of the positions and velocities carry the advice (VmFlags
    # "hg"); not asked, not.  Either way the values are the same.  (Whether the kernel then
    # gives huge pages depends on its free memory: the benchmark reports the MiB it gave.)
    n = 400_000
    runs = {}
    for on in (True, False):
        _core.set_huge_pages(on)
        m = bed(n)
        m.balls.velocity[:] = 1e-3
        maps = [mapping_at(a.__array_interface__["data"][0]) for a in (m.balls.position, m.balls.velocity)]
        for a, mp in zip((m.balls.position, m.balls.velocity), maps):
            start = a.__array_interface__["data"][0]
            assert start % (2 << 20) == 0
            assert ("hg" in mp["VmFlags"]) is on, mp
            assert mp["start"] <= start and start + a.nbytes <= mp["end"], mp   # one mapping holds it all
        runs[on] = (np.array(m.balls.position), np.array(m.balls.velocity))
        del m
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    np.testing.assert_array_equal(runs[True][1], runs[False][1])


def compressed_lattice(threads: int) -> seepdem.Model:
    """50^3 balls (radii 0.9 to 1 mm) on a cubic lattice of 2 mm, moving in a uniform compression
    (v = -10 x [1/s]): each pair touches once the strain has closed its gap, so the contacts
    (24 bytes of history each) come a few thousand a step and the history's block passes 4 MB
    (a mapping of its own) about 450 steps in and keeps growing, a little every step, to about
    6 MB."""
    k = 50
    g = (np.arange(k) - (k - 1) / 2) * 2e-3
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(5)
    m = seepdem.Model(threads=threads)
    m.add_balls(pos, rng.uniform(0.9e-3, 1.0e-3, len(pos)), density=2600.0)
    m.set_contact(seepdem.LinearContact(kn=1e4, ks=5e3, friction=0.5, damping_normal=0.5))
    m.balls.velocity[:] = -10.0 * pos
    m.dt = 1e-5
    m.allow_large_timestep = True
    return m


@pytest.mark.parametrize("threads", [1, 2])
def test_the_history_grows_past_4_mb_with_and_without_huge_pages(restore_switch, threads):
    # The history lives in a Buffer whose block past 4 MB is a mapping of its own, remapped as
    # it grows (mremap).  With the advice on, the block must stay one mapping that can grow (an
    # advice for part of it made two, and mremap cannot grow across them: bad_alloc, which
    # ended the process).  The runs with and without must agree to the bit.
    # The third run turns the switch on at step 400 (a block made without the advice grows
    # with it), the fourth off (an advised block grows without).
    out = {}
    for case, (first, then) in {"on": (True, True), "off": (False, False), "turned on": (False, True),
                                "turned off": (True, False)}.items():
        _core.set_huge_pages(first)
        m = compressed_lattice(threads)
        m.cycle(400)
        _core.set_huge_pages(then)
        m.cycle(40)
        mb = []
        for _ in range(6):
            m.cycle(20)
            mb.append(24 * m._engine.num_history_records / 2**20)
        out[case] = (mb, np.array(m.balls.position), np.array(m.balls.velocity))
        del m
    mb = out["on"][0]
    grown = [b > a for a, b in zip(mb, mb[1:]) if a > 4.0]
    assert len(grown) >= 3 and all(grown), mb   # past 4 MB, growing at every check
    for case in ("off", "turned on", "turned off"):
        assert out[case][0] == out["on"][0], case
        np.testing.assert_array_equal(out[case][1], out["on"][1])
        np.testing.assert_array_equal(out[case][2], out["on"][2])
