"""run(), the GIL released while stepping, Ctrl-C, one thread at a time, and the
progress bar."""

import signal
import sys
import threading
import time

import pytest

import droplet
import droplet._progress


def test_run_advances_by_the_duration(block):
    sim = block.build(threads=1)
    report = sim.run(0.05, progress=False)
    # Fixed steps of 5e-4 s: the run ends on the first step at or past 0.05 s.
    assert 0.05 - 1e-9 <= sim.time < 0.05 + 5e-4
    assert report.step == sim.step_count == 100
    sim.run(0.01, progress=False)
    assert sim.time == pytest.approx(0.06, abs=5e-4)


def test_the_callback_is_called_every_interval(block):
    sim = block.build(threads=1)
    times = []
    sim.run(0.1, every=0.02, callback=lambda s: times.append(s.time), progress=False)
    assert len(times) == 5
    for k, t in enumerate(times, start=1):
        # The first step at or past k * every.
        assert k * 0.02 - 1e-9 <= t < k * 0.02 + 5e-4, (k, t)


def test_without_an_interval_the_callback_sees_every_step(block):
    sim = block.build(threads=1)
    steps = []
    sim.run(0.005, callback=lambda s: steps.append(s.step_count), progress=False)
    assert steps == list(range(1, 11))


def test_a_callback_returning_false_stops_the_run(block):
    sim = block.build(threads=1)
    calls = []

    def stop_at_third(s):
        calls.append(s.time)
        return len(calls) < 3

    sim.run(1.0, every=0.01, callback=stop_at_third, progress=False)
    assert len(calls) == 3
    assert sim.time == pytest.approx(0.03, abs=5e-4)


def test_a_callback_error_stops_the_run_and_propagates(block):
    sim = block.build(threads=1)

    def fail(s):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        sim.run(1.0, every=0.01, callback=fail, progress=False)
    assert sim.time == pytest.approx(0.01, abs=5e-4)
    sim.step()  # still usable


def test_bad_run_arguments_are_refused(block):
    sim = block.build(threads=1)
    with pytest.raises(ValueError, match="positive number of seconds"):
        sim.run(0.0)
    with pytest.raises(ValueError, match="positive number of seconds"):
        sim.run(float("nan"))
    with pytest.raises(ValueError, match="give a callback too"):
        sim.run(0.1, every=0.01)
    with pytest.raises(ValueError, match="every must be"):
        sim.run(0.1, every=-1.0, callback=print)
    with pytest.raises(ValueError, match="callable"):
        sim.run(0.1, callback=3)
    assert sim.step_count == 0


def test_the_gil_is_released_while_stepping(big_block):
    sim = big_block.build(threads=1)
    sim.step()
    start = time.perf_counter()
    sim.step(5)
    per_step = (time.perf_counter() - start) / 5
    steps = max(10, int(0.5 / per_step))  # about half a second of stepping

    count = 0
    stop = threading.Event()

    def spin():
        nonlocal count
        while not stop.is_set():
            count += 1

    other = threading.Thread(target=spin)
    other.start()
    time.sleep(0.02)
    before = count
    start = time.perf_counter()
    sim.step(steps)
    stepping = time.perf_counter() - start
    during = count - before
    stop.set()
    other.join()
    # A pure-Python loop runs well above 100k iterations a second on one core; with the
    # GIL held for the whole call it would not run at all (not even between chunks:
    # check_signals keeps it).
    assert stepping > 0.2
    assert during > 10_000 * stepping, (during, stepping)


def test_a_second_thread_gets_an_error_not_a_deadlock(big_block):
    sim = big_block.build(threads=1)
    errors = []
    worker = threading.Thread(target=lambda: sim.run(0.05, progress=False))
    worker.start()
    deadline = time.monotonic() + 30
    while worker.is_alive() and time.monotonic() < deadline:
        try:
            sim.positions
        except RuntimeError as e:
            errors.append(str(e))
        time.sleep(0.001)
    worker.join()
    assert errors and "in use by another thread" in errors[0]
    assert sim.time >= 0.05 - 1e-9  # the run was not disturbed


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT from a thread")
def test_ctrl_c_stops_a_run_cleanly(big_block):
    sim = big_block.build(threads=1)
    n = len(sim)
    timer = threading.Timer(0.3, lambda: signal.raise_signal(signal.SIGINT))
    timer.start()
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        sim.run(100.0, progress=False)
    elapsed = time.perf_counter() - start
    timer.join()
    # Stopped within a chunk (50 ms) or so of the signal, long before the end.
    assert elapsed < 5.0
    stopped_at = sim.time
    assert 0 < stopped_at < 100.0
    report = sim.step(2)  # usable, and consistent
    assert report.step == sim.step_count and sim.time > stopped_at
    assert len(sim) == n and sim.particles_outside == 0


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT from a thread")
def test_ctrl_c_stops_a_long_step_call(big_block):
    sim = big_block.build(threads=1)
    timer = threading.Timer(0.3, lambda: signal.raise_signal(signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        sim.step(1_000_000)
    timer.join()
    assert 0 < sim.step_count < 1_000_000
    sim.step()


def test_the_plain_bar_draws_on_an_interactive_stderr(block, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)  # as if tqdm were not installed
    monkeypatch.setattr(droplet._progress, "_interactive", lambda stream: True)
    block.build(threads=1).run(0.02)
    err = capsys.readouterr().err
    assert "test block: 100% [" + "#" * 30 + "]" in err
    assert "0.020/0.020 s simulated" in err
    assert err.endswith("\n")


def test_no_bar_when_stderr_is_not_interactive_or_progress_is_off(block, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    monkeypatch.setattr(droplet._progress, "_interactive", lambda stream: False)
    sim = block.build(threads=1)
    sim.run(0.01)
    monkeypatch.setattr(droplet._progress, "_interactive", lambda stream: True)
    sim.run(0.01, progress=False)
    assert capsys.readouterr().err == ""


def test_the_text_bar_reports_progress_in_simulated_seconds():
    import io

    out = io.StringIO()
    bar = droplet._progress.TextBar(2.0, "scene", stream=out)
    bar.update(0.5, "t=0.500s")
    bar.close()
    text = out.getvalue()
    assert "scene:  25% [" in text and "0.500/2.000 s simulated" in text
    assert "scene: 25%" not in text and text.endswith("\n")
