"""Progress in a log: a line every few seconds at most and one at the end, never redraws."""

import io

from forcealign.progress import LineProgress, progress_bar


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_a_non_terminal_gets_a_line_per_interval_not_per_update():
    clock, stream = _Clock(), io.StringIO()
    bar = LineProgress(total=1000, initial=100, desc="collect", unit="sample", stream=stream, every_s=10.0, clock=clock)
    for k in range(900):
        clock.now = k * 0.05  # 45 s in all: lines at 10, 20, 30 and 40 s
        bar.update(1)
        bar.set_postfix(failed=0)
    bar.close()
    bar.close()  # once only
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert len(lines) == 5, lines
    assert lines[0].startswith("collect: ") and "sample/s" in lines[0] and "s left" in lines[0] and "failed=0" in lines[0]
    assert lines[-1].startswith("collect: 1000/1000 samples") and lines[-1].endswith("(done)")


def test_iterating_counts_and_closes():
    stream = io.StringIO()
    assert list(progress_bar(range(3), desc="training", unit="epoch", stream=stream)) == [0, 1, 2]
    assert stream.getvalue().splitlines() == [stream.getvalue().splitlines()[0]]
    assert stream.getvalue().startswith("training: 3/3 epochs")


def test_disabled_prints_nothing():
    stream = io.StringIO()
    bar = progress_bar(total=5, desc="evaluate", unit="trial", enabled=False, stream=stream)
    bar.update(5)
    bar.close()
    assert stream.getvalue() == ""
