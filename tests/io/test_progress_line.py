"""The progress line (seepdem.io.progress): ETA from the step rate, one line per interval off a
terminal, a redrawn line on one, and the upper-bound ETA of a run until equilibrium."""
import io

from seepdem.io.progress import Progress, format_duration


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class TTY(io.StringIO):
    def isatty(self):
        return True


def test_lines_every_interval_with_eta():
    clock, out = Clock(), io.StringIO()
    p = Progress(1000, stream=out, interval=10.0, clock=clock)
    assert not p.tty and p.due()
    clock.t = 2.0
    assert p.update(100, {"t": "0.1 s"})                   # the first update prints
    clock.t = 5.0
    assert not p.due() and not p.update(250)               # 3 s later: not yet
    clock.t = 12.5
    assert p.update(500, {"t": "0.5 s"})
    p.close(1000, {"t": "1 s"})
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in out.getvalue()
    assert lines[1] == "[##########----------]  50%  step 500/1000  ETA 12 s  40 steps/s  t 0.5 s"
    assert lines[2].startswith("[####################] 100%  step 1000/1000  done")


def test_terminal_redraws_one_line():
    clock, out = Clock(), TTY()
    p = Progress(200, exact=False, stream=out, tty_interval=0.25, clock=clock)
    clock.t = 1.0
    p.update(50, {"force ratio": "0.3"})
    clock.t = 1.1
    assert not p.update(60)
    clock.t = 2.0
    p.update(100)
    p.close(120)                                           # at equilibrium before the limit
    text = out.getvalue()
    last = text.rstrip("\n").split("\r")[-1]
    assert last.startswith("[############--------]  60%  step 120 (at most 200)  done")
    assert text.count("\r") == 3 and text.endswith("\n") and text.count("\n") == 1
    first = text.split("\r")[1]
    assert "step 50 (at most 200)" in first and "ETA <= 3.0 s" in first and "force ratio 0.3" in first


def test_format_duration():
    assert [format_duration(s) for s in (3.21, 42.0, 600.0, 9000.0)] == ["3.2 s", "42 s", "10.0 min", "2.5 h"]
    assert format_duration(float("inf")) == "?"
