"""Two processes on one OUT: a held cell is skipped and come back to; a killed owner's lock is taken over."""

import os
import signal
import subprocess
import sys
import time

from distill.labels.atomic import write_text_atomic
from distill.reproduce.lock import cell_lock, held_when_free, run_when_free


def test_a_held_cell_is_skipped_then_run_once_free(tmp_path):
    cell = tmp_path / "cells" / "gt" / "seed0"
    log, runs = [], []
    with cell_lock(cell) as first:
        assert first and f'"pid": {os.getpid()}' in (cell / ".lock").read_text()
        with cell_lock(cell) as second:  # another open of the lock file: refused while the first holds it
            assert second is False
    assert not (cell / ".lock").exists()

    held = {"n": 1}

    def task_b():  # another process holds B for one pass
        if held["n"]:
            held["n"] -= 1
            return None
        runs.append("b")
        return {"cell": "b"}

    def task_a():
        runs.append("a")
        return {"cell": "a"}

    out = run_when_free([task_b, task_a], log.append, poll_s=0)
    assert out == [{"cell": "b"}, {"cell": "a"}] and runs == ["a", "b"]
    assert log == []  # a pass that ran something does not wait


def test_a_live_owner_keeps_the_cell_and_a_killed_one_loses_it(tmp_path):
    cell = tmp_path / "c"
    code = ("import sys, time; from distill.reproduce.lock import cell_lock\n"
            "with cell_lock(__import__('pathlib').Path(sys.argv[1])) as mine:\n"
            "    print(mine, flush=True); time.sleep(60)\n")
    owner = subprocess.Popen([sys.executable, "-c", code, str(cell)], stdout=subprocess.PIPE, text=True)
    try:
        assert owner.stdout.readline().strip() == "True"
        with cell_lock(cell) as mine:
            assert mine is False
        owner.send_signal(signal.SIGKILL)
        owner.wait(timeout=10)
        time.sleep(0.1)
        assert (cell / ".lock").exists()  # the killed owner left its file behind
        with cell_lock(cell) as mine:
            assert mine
    finally:
        owner.kill()


def test_waiting_is_logged_when_nothing_can_run(tmp_path):
    log, calls = [], {"n": 0}

    def task():
        calls["n"] += 1
        return None if calls["n"] < 3 else {"ok": True}

    assert run_when_free([task], log.append, poll_s=0) == [{"ok": True}]
    assert log == ["waiting for another process to finish 1 cell(s)"] * 2


def test_the_proxies_are_scored_once_for_every_process_on_one_out(tmp_path, monkeypatch):
    import threading

    from distill.reproduce import quality

    calls = []

    def scored(labels, masked):
        calls.append((labels, masked))
        return [{"label": "proxies (label quality)", "scores": {"F1-All": 12.5}, "n": len(calls)}]

    monkeypatch.setattr(quality, "proxy_quality", scored)
    out, log = tmp_path / "out", []
    first = quality.shared_proxy_quality(out, tmp_path / "labels", True, "k1", log.append)
    again = quality.shared_proxy_quality(out, tmp_path / "labels", True, "k1", log.append)
    assert first == again and calls == [(tmp_path / "labels", True)]  # the second reads OUT/quality.json
    other = quality.shared_proxy_quality(out, tmp_path / "labels", True, "k2", log.append)  # relabelled: rescored
    assert other[0]["n"] == 2 and len(calls) == 2
    # another process holds the lock: this one waits, then reads what the holder wrote instead of scoring again
    with cell_lock(out / "quality"):
        waiter = threading.Thread(target=lambda: log.append(
            quality.shared_proxy_quality(out, tmp_path / "labels", False, "k3", log.append, poll_s=0.05)))
        waiter.start()
        time.sleep(0.3)
        assert waiter.is_alive() and len(calls) == 2
        write_text_atomic(out / quality.QUALITY, '{"key": "k3", "masked": false, "rows": [{"label": "theirs"}]}')
    waiter.join(5)
    assert log[-1] == [{"label": "theirs"}] and len(calls) == 2
    assert "waiting for another process to finish 1 proxy scoring" in log


def test_a_damaged_quality_file_is_scored_again_and_said_so(tmp_path, monkeypatch):
    from distill.reproduce import quality

    calls = []
    monkeypatch.setattr(quality, "proxy_quality", lambda labels, masked: calls.append(1) or [{"label": "fresh"}])
    out, log = tmp_path / "out", []
    out.mkdir()
    (out / quality.QUALITY).write_text('{"key": "k1", "mas')  # cut short
    assert quality.shared_proxy_quality(out, tmp_path / "labels", False, "k1", log.append) == [{"label": "fresh"}]
    assert calls == [1] and any("quality.json: unreadable (JSONDecodeError)" in m for m in log)
    assert quality.shared_proxy_quality(out, tmp_path / "labels", False, "k1", log.append) == [{"label": "fresh"}]
    assert calls == [1]  # the rewritten file is read


def test_a_second_process_waits_for_the_first_to_prepare(tmp_path):
    """The second `reproduce` on one OUT waits for the first's labels instead of failing on their lock."""
    code = ("import sys, time; from pathlib import Path; from distill.reproduce.lock import held_when_free\n"
            "with held_when_free(Path(sys.argv[1]), print, 'prepare'):\n"
            "    print('held', flush=True); time.sleep(float(sys.argv[2]))\n")
    owner = subprocess.Popen([sys.executable, "-c", code, str(tmp_path), "1.5"], stdout=subprocess.PIPE, text=True)
    try:
        assert owner.stdout.readline().strip() == "held"
        log = []
        t0 = time.perf_counter()
        with held_when_free(tmp_path, log.append, f"prepare {tmp_path}", poll_s=0.05):
            waited = time.perf_counter() - t0  # the first let go after its 1.5 s
        assert log == [f"waiting for another process to prepare {tmp_path}"]  # said once, not per poll
        assert waited > 0.5
        assert not (tmp_path / ".lock").exists()
    finally:
        owner.kill()


def test_prepare_waits_on_out_while_another_process_prepares(tmp_path, monkeypatch):
    from distill.reproduce import run as reproduce_run

    code = ("import sys, time; from pathlib import Path; from distill.labels.lock import LabelsLock\n"
            "with LabelsLock(Path(sys.argv[1])):\n"
            "    print('held', flush=True); time.sleep(1.0)\n")
    owner = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    sleep = time.sleep
    monkeypatch.setattr(reproduce_run, "_prepare", lambda req, preset, out, log: "done")
    monkeypatch.setattr(time, "sleep", lambda s: sleep(0.05))  # poll fast
    try:
        assert owner.stdout.readline().strip() == "held"
        log = []
        req = reproduce_run.Table2Request(preset="smoke", out=tmp_path)
        assert reproduce_run.prepare(req, None, log.append) == "done"
        assert log == [f"waiting for another process to prepare {tmp_path} (labels, initial weights)"]
        owner.wait(timeout=10)
    finally:
        owner.kill()
