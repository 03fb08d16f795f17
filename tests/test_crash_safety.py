"""Results survive the real world, tested from outside the process: SIGKILL at random instants and right at a
write, a damaged chunk file, two processes on one output, a forgotten --resume, signals."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

GRID = ["sweep", "--lam", "0,0.5,1", "--delay-ms", "0,40", "--freq-hz", "100,1000", "--duty", "1", "--duration", "1.2",
        "--chunk", "2", "--no-plots", "--quiet", "--backend", "native"]
KILL_DURING_WRITE = Path(__file__).resolve().parents[2] / "shared" / "tools" / "kill-during-write"


@pytest.fixture(scope="module", autouse=True)
def private_cache(tmp_path_factory):
    os.environ["MJXSWEEP_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax_cache"))


def cli(*args, check=True, **kw):
    proc = subprocess.run([sys.executable, "-m", "mjxsweep", *args], capture_output=True, text=True, timeout=600, **kw)
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


def _foreground_signals():
    """In the child: SIGINT, SIGTERM and SIGHUP as a foreground command has them. A test run in the background
    (`cmd &` in a script) inherits SIGINT ignored, and mjxsweep rightly keeps an ignored signal ignored."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "mjxsweep", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_foreground_signals)


def partial(out: Path) -> Path:
    return out.with_name(out.name + ".partial")


def finish(out: Path) -> None:
    """Bring an interrupted output to its finished file: --resume when a partial exists, else a plain run."""
    if partial(out).exists():
        cli(*GRID, "--out", str(out), "--resume")
    elif not out.exists():
        cli(*GRID, "--out", str(out))


def same_results(a: Path, b: Path) -> None:
    with h5py.File(a) as fa, h5py.File(b) as fb:
        assert fa.attrs["config_digest"] == fb.attrs["config_digest"]
        for name, ds in fa.items():
            if isinstance(ds, h5py.Dataset):
                np.testing.assert_array_equal(ds[...], fb[name][...], err_msg=name)
        for group in ("trajectories", "reference"):
            for name, ds in fa[group].items():
                np.testing.assert_array_equal(ds[...], fb[group][name][...], err_msg=f"{group}/{name}")


@pytest.fixture(scope="module")
def reference_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "full.h5"
    cli(*GRID, "--out", str(out))
    return out


SLOW = pytest.mark.slow  # the same fault again, at more instants or by another signal (python -m pytest -m slow)


def _wait_for(proc, ready, timeout_s: float = 300.0) -> None:
    """Until `ready()` holds or the process ends: an observable state, not a sleep a loaded machine can outrun."""
    deadline = time.monotonic() + timeout_s
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)


@pytest.mark.parametrize("trials", [pytest.param(n, marks=SLOW) for n in (4, 10, 100)])  # default: the kill tests below
def test_sigkill_at_random_instants_always_resumes_to_the_same_file(reference_file, tmp_path, trials):
    """SIGKILL at instants spread over the run: each trial waits for one stage (the process started, the partial
    folder made, k of the 5 chunks stored, the final file written), then a random extra 0-50 ms, then kills."""
    rng = random.Random(trials)
    outcomes = []
    for trial in range(trials):
        out = tmp_path / f"t{trial}.h5"
        chunks = lambda: len(list(partial(out).glob("chunk-*.npz"))) if partial(out).is_dir() else -1
        stage = trial % 4
        k = rng.randint(1, 4)
        ready = [lambda: True, lambda: partial(out).is_dir(), lambda: chunks() >= k, lambda: out.exists()][stage]
        proc = start(*GRID, "--out", str(out))
        _wait_for(proc, ready)
        time.sleep(0.05 * rng.random())
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        outcomes.append("finished" if out.exists() and not partial(out).exists() else
                        f"{len(list(partial(out).glob('chunk-*.npz')))} chunks" if partial(out).exists() else "none")
        finish(out)
        same_results(reference_file, out)
        assert not partial(out).exists() and not list(tmp_path.glob(f"t{trial}.h5.tmp*"))
    assert any("chunks" in o and not o.startswith("0") for o in outcomes), outcomes  # some kills hit mid-run


@pytest.mark.skipif(not KILL_DURING_WRITE.is_file(), reason="../shared/tools/kill-during-write is not here")
@pytest.mark.parametrize("nth", [1, pytest.param(3, marks=SLOW)])
def test_sigkill_right_at_a_write_loses_at_most_that_chunk(reference_file, tmp_path, nth):
    out = tmp_path / "x.h5"
    proc = subprocess.run([sys.executable, str(KILL_DURING_WRITE), str(partial(out)), str(nth), "--", sys.executable,
                           "-m", "mjxsweep", *GRID, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr
    finish(out)
    same_results(reference_file, out)


@SLOW  # the default tier's check of a damaged chunk: tests/test_storage.py
def test_a_damaged_chunk_is_found_and_computed_again(reference_file, tmp_path):
    out = tmp_path / "x.h5"
    proc = start(*GRID, "--out", str(out))
    deadline = time.time() + 120
    while len(list(partial(out).glob("chunk-*.npz"))) < 2 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    chunk = sorted(partial(out).glob("chunk-*.npz"))[0]
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte
    chunk.write_bytes(bytes(data))
    cli(*GRID, "--out", str(out), "--resume")
    same_results(reference_file, out)
    with h5py.File(out) as fh:
        assert '"damaged_chunks_recomputed": 1' in fh.attrs["timings"] or fh.attrs["damaged_chunks_recomputed"] == 1


def test_a_second_sweep_on_the_same_output_is_refused_at_once(reference_file, tmp_path):
    out = tmp_path / "x.h5"
    first = start(*GRID, "--out", str(out))
    deadline = time.time() + 120
    while not out.with_name(out.name + ".lock").exists() and time.time() < deadline:
        time.sleep(0.02)
    first.send_signal(signal.SIGSTOP)  # hold the first one while it holds the output (it cannot finish first)
    try:
        second = cli(*GRID, "--out", str(out), "--force", check=False)
    finally:
        first.send_signal(signal.SIGCONT)
    assert second.returncode == 2 and f"pid {first.pid}" in second.stderr, second.stderr
    assert second.stderr.count("\n") == 1
    assert first.wait(timeout=600) == 0
    same_results(reference_file, out)


@pytest.mark.slow
def test_a_partial_is_never_dropped_without_resume_or_force(tmp_path):
    out = tmp_path / "x.h5"
    proc = start(*GRID, "--out", str(out))
    while not list(partial(out).glob("chunk-*.npz")) and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = sorted(p.name for p in partial(out).iterdir())
    again = cli(*GRID, "--out", str(out), check=False)
    assert again.returncode == 2 and "--resume" in again.stderr and "--force" in again.stderr
    assert sorted(p.name for p in partial(out).iterdir()) == before
    other = cli(*GRID[:-2], "--backend", "mjx", "--out", str(out), "--resume", check=False)
    assert other.returncode == 2 and "backend" in other.stderr  # rows of two backends never mix
    cli(*GRID, "--out", str(out), "--resume")
    done = cli(*GRID, "--out", str(out), "--resume")
    assert "is complete; nothing to do" in done.stdout


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), pytest.param(signal.SIGHUP, 129, marks=SLOW),
                                      pytest.param(signal.SIGINT, 130, marks=SLOW)])
def test_signals_stop_the_sweep_keep_what_is_done_and_say_how_to_resume(reference_file, tmp_path, sig, code):
    out = tmp_path / "x.h5"
    proc = start(*GRID, "--out", str(out))
    while not list(partial(out).glob("chunk-*.npz")) and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "--resume" in err and "Traceback" not in err
    cli(*GRID, "--out", str(out), "--resume")
    same_results(reference_file, out)


@pytest.fixture
def small_disk(tmp_path):
    """A real 3 MiB tmpfs (root only; skipped where it cannot be mounted), unmounted afterwards."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("room_kb", [pytest.param(12, marks=SLOW), 60])  # full during the chunks, at the final file
def test_a_full_disk_is_one_line_and_a_resume_finishes(reference_file, small_disk, room_kb):
    free = os.statvfs(small_disk).f_bavail * os.statvfs(small_disk).f_frsize
    filler = small_disk / "filler"
    filler.write_bytes(b"\0" * (free - room_kb * 1024))
    out = small_disk / "x.h5"
    full = cli(*GRID, "--out", str(out), check=False)
    assert full.returncode == 2 and full.stderr.count("\n") == 1, full.stderr
    assert "No space left on device" in full.stderr and "Traceback" not in full.stderr
    assert not out.exists() and not [p for p in small_disk.rglob("*tmp*")]
    filler.unlink()
    finish(out)
    same_results(reference_file, out)


def test_a_full_disk_while_drawing_figures_is_one_line(reference_file, small_disk, capsys):
    """`plot` into a full disk: one line naming the figure, exit 2, no half-written PNG or .tmp left."""
    from mjxsweep.cli.commands import main

    free = os.statvfs(small_disk).f_bavail * os.statvfs(small_disk).f_frsize
    (small_disk / "filler").write_bytes(b"\0" * (free - 8 * 1024))
    figures = small_disk / "figures"
    assert main(["plot", str(reference_file), "--out-dir", str(figures), "--no-overlay"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mjxsweep: error: figure: cannot write") and "No space left" in err
    assert not [p for p in small_disk.rglob("*.tmp")] and all(p.stat().st_size > 0 for p in figures.glob("*.png"))


@pytest.mark.parametrize("after_s", [pytest.param(t, marks=SLOW) for t in (0.5, 1.5, 3.0)])
def test_an_early_sigint_is_never_swallowed(tmp_path, after_s):
    """SIGINT at fixed instants: during the imports, the backend start or the compile, depending on the machine's
    speed (slow tier: a loaded machine shifts the instants; the default tier waits for a stage instead, below)."""
    out = tmp_path / "x.h5"
    proc = start(*GRID[:-2], "--backend", "mjx", "--out", str(out))
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-2000:]
    assert not out.exists() and "Traceback" not in err


def test_a_sigint_once_the_output_is_locked_stops_the_sweep(tmp_path):
    """SIGINT as soon as OUT.lock exists (the imports done, the plan made, the MJX compile about to start or under
    way): exit 130 with one line, no output file, and --resume finishes it."""
    out = tmp_path / "x.h5"
    proc = start(*GRID[:-2], "--backend", "mjx", "--out", str(out))
    lock = tmp_path / "x.h5.lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and err.strip().count("\n") == 0, err[-2000:]
    assert err.startswith("mjxsweep: stopped by SIGINT") and not out.exists() and "Traceback" not in err


RACE = """
import itertools, os, random, signal, sys, threading, warnings
from pathlib import Path
from mjxsweep.cli.signals import Stopped, install_stop_handlers
from mjxsweep.storage.chunkstore import atomic_write, new_folder
from mjxsweep.storage.results import write_bytes_atomic
warnings.simplefilter("default")  # as cli.main has it
warnings.formatwarning = lambda msg, cat, *a, **k: f"warning: {msg}\\n"
folder, data, rng, stops = Path(sys.argv[1]), os.urandom(1 << 16), random.Random(0), 0
fresh = itertools.count()
for trial in range(int(sys.argv[2])):
    previous, received = install_stop_handlers()
    timer = threading.Timer(rng.uniform(0, 0.004), os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()  # in the try: a timer of nearly 0 s may fire before start returns
        while not received:  # a signal the handler saw but whose Stopped got lost ends the loop too (and fails)
            write_bytes_atomic(folder / "f.bin", data)
            atomic_write(folder, "g.bin", data)
            (folder / "f.bin").read_bytes()
            new_folder(folder / f"sub{next(fresh)}", "meta.json", data)
    except Stopped:
        stops += 1
    timer.join()
    for s, handler in previous.items():
        signal.signal(s, handler)
print("stops", stops, sorted(p.name for p in folder.iterdir() if not p.name.startswith("sub")))
"""


def test_a_signal_in_the_middle_of_a_write_or_a_read_leaves_no_temporary_file_and_no_warning(tmp_path):
    """A real SIGINT at 1000 random instants of a loop of the library's writes (HDF5 and figures, chunks, a new
    partial folder) and a standard-library read, in a child with the CLI's handlers and warning filters: each stops
    the loop, no `.tmp` file or hidden folder is left, and nothing warns of an unclosed file (a signal between a
    file's open and its `with` used to, as one more line after "stopped by SIGINT")."""
    proc = subprocess.run([sys.executable, "-c", RACE, str(tmp_path), "1000"], capture_output=True, text=True,
                          timeout=300, preexec_fn=_foreground_signals)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-2000:]
    assert proc.stdout.strip() == "stops 1000 ['f.bin', 'g.bin']", proc.stdout
