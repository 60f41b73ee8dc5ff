"""The shared progress line: what it draws, when it ends its line, and that it is silent when disabled."""

from __future__ import annotations

import io

from drmpc.studies import ProgressLine


def test_the_bar_is_redrawn_in_place_and_ended_when_done():
    out = io.StringIO()
    line = ProgressLine(True, out, width=10)
    line.update(0, 4, "seeds")
    line.update(1, 4)
    line.update(4, 4, "all done")
    assert out.getvalue() == "\r  [----------] 0/4 seeds\r  [##--------] 1/4\r  [##########] 4/4 all done\n"
    line.close()  # the line is already ended
    assert out.getvalue().endswith("all done\n")


def test_close_ends_an_interrupted_bar_once():
    out = io.StringIO()
    line = ProgressLine(True, out, width=4)
    line.update(1, 3, "x")
    line.close()
    line.close()
    assert out.getvalue() == "\r  [#---] 1/3 x\n"


def test_without_a_bar_every_update_is_a_line_of_its_own():
    out = io.StringIO()
    line = ProgressLine(True, out, bar=False)
    line.update(2, 8, "robust seed 3: cost 716.6, safe (1.2 s)")
    line.update(3, 8)
    line.close()
    assert out.getvalue() == "  [2/8] robust seed 3: cost 716.6, safe (1.2 s)\n  [3/8]\n"


def test_a_disabled_line_writes_nothing():
    out = io.StringIO()
    line = ProgressLine(False, out)
    line.update(1, 2, "x")
    line.update(2, 2, "y")
    line.close()
    assert out.getvalue() == ""
    assert line.elapsed() >= 0.0


def test_the_default_stream_is_stderr_at_the_time_of_writing(capsys):
    line = ProgressLine(True, width=2)
    line.update(0, 0)  # an empty job: nothing was done, and the line is ended (done == total)
    captured = capsys.readouterr()
    assert captured.err == "\r  [--] 0/0\n" and captured.out == ""
