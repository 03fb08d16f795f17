"""Storage by itself: a results file read back is what was written, or one StorageError (never a partial reading);
figures and folders follow the same rule; the lock removes the folders it made."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from mjxsweep.core.config import make_config
from mjxsweep.robots import get_robot
from mjxsweep.storage import OutputLock, StorageError, make_dir, read_results, write_figure
from mjxsweep.storage.chunkstore import META, ChunkStore, partial_dir
from mjxsweep.storage.results import write_results


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A small results file written by the storage layer alone (metrics made up: nothing is simulated)."""
    cfg = make_config({"lam": [0.0, 0.5, 1.0], "delay_ms": [0.0, 20.0], "freq_hz": [1000.0], "duty": [1.0]})
    rng = np.random.default_rng(0)
    metrics = {"status": rng.integers(0, 3, cfg.n_configs).astype(np.int8),
               "viable": rng.integers(0, 2, cfg.n_configs).astype(bool),
               "settling_time_s": rng.uniform(0, 1, cfg.n_configs).astype(np.float32),
               "final_height_m": rng.uniform(0.2, 0.4, cfg.n_configs).astype(np.float32)}
    path = tmp_path_factory.mktemp("storage") / "r.h5"
    write_results(path, cfg, metrics, reference=None, trajectories={}, traj_dt_s=0.001, attrs={"device": "cpu"})
    return path


def _same(a, b):
    assert a["axes"].keys() == b["axes"].keys() and a["metrics"].keys() == b["metrics"].keys()
    for part in ("axes", "metrics"):
        for k in a[part]:
            np.testing.assert_array_equal(a[part][k], b[part][k], err_msg=k)
    assert a["config"] == b["config"]


@pytest.mark.parametrize("seed", range(40))
def test_flipped_bytes_are_refused_or_change_nothing(written, tmp_path, seed):
    good = read_results(written)
    data = bytearray(written.read_bytes())
    for i in np.random.default_rng(seed).integers(0, len(data), 1 + seed % 4):
        data[i] ^= 0xFF
    bad = tmp_path / "flipped.h5"
    bad.write_bytes(bytes(data))
    try:
        back = read_results(bad)
    except StorageError as err:
        assert "\n" not in str(err) and str(err).startswith("file: ")
        return
    _same(back, good)  # the flip hit bytes that hold no content


def test_an_edited_value_is_refused(written, tmp_path):
    import h5py
    import shutil

    edited = tmp_path / "edited.h5"
    shutil.copy(written, edited)
    with h5py.File(edited, "r+") as fh:
        fh["final_height_m"][0, 0, 0, 0] = 0.5
    with pytest.raises(StorageError, match="do not match the digest written with it"):
        read_results(edited)


def test_a_figure_goes_through_the_atomic_writer(tmp_path):
    fig = Figure()
    fig.add_subplot().plot([0, 1])
    out = write_figure(fig, tmp_path / "new" / "f.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(tmp_path.glob("new/*.tmp"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(StorageError, match="^figure: cannot write"):
        write_figure(fig, tmp_path / "file" / "f.png")
    with pytest.raises(StorageError, match="^out_dir: .* is a file, not a directory"):
        make_dir(tmp_path / "file", "out_dir")
    with pytest.raises(StorageError, match="^out_dir: cannot make the folder .*: Not a directory"):
        make_dir(tmp_path / "file" / "sub", "out_dir")


def test_the_lock_removes_only_the_empty_folders_it_made(tmp_path):
    with OutputLock(tmp_path / "a" / "b" / "out.h5"):
        assert (tmp_path / "a" / "b" / "out.h5.lock").is_file()
    assert not (tmp_path / "a").exists()
    with OutputLock(tmp_path / "c" / "out.h5"):
        (tmp_path / "c" / "out.h5").write_text("kept")
    assert (tmp_path / "c" / "out.h5").is_file()


@pytest.mark.parametrize("meta", ["[]", "not json", '{"format": "mjxsweep.chunks/1"}', ""])
def test_a_damaged_partial_meta_is_one_storage_error(tmp_path, meta):
    cfg = make_config({"lam": [1.0], "delay_ms": [0.0], "freq_hz": [1000.0], "duty": [1.0]})
    out = tmp_path / "x.h5"
    partial_dir(out).mkdir()
    (partial_dir(out) / META).write_text(meta)
    with pytest.raises(StorageError) as err:
        ChunkStore(out, cfg, resume=True, force=False, backend="native", robot=get_robot("leg"))
    assert "\n" not in str(err.value) and str(err.value).startswith("resume: ")
    assert (partial_dir(out) / META).read_text() == meta  # untouched


def test_a_batch_job_resumes_only_a_partial_folder_its_own_kind_made(tmp_path):
    from mjxsweep.storage.chunkstore import batch_job

    out = tmp_path / "b.h5"
    with pytest.raises(RuntimeError):  # an interrupted boundary search keeps its folder
        with batch_job(out, resume=False, force=False, what="boundary search") as store:
            store.put("round-1", "0" * 16, {"x": np.arange(3)})
            raise RuntimeError("killed")
    kept = sorted(p.name for p in partial_dir(out).iterdir())
    with pytest.raises(StorageError, match="holds the partial results of boundary search, not of this identification"):
        with batch_job(out, resume=True, force=False, what="identification"):
            pass
    sweep = tmp_path / "s.h5"
    partial_dir(sweep).mkdir()
    (partial_dir(sweep) / META).write_text("{}")
    (partial_dir(sweep) / "chunk-0-8.0123456789abcdef.npz").write_bytes(b"a sweep's chunk")
    with pytest.raises(StorageError, match="holds the partial results of a sweep"):
        with batch_job(sweep, resume=True, force=False, what="boundary search"):
            pass
    assert sorted(p.name for p in partial_dir(out).iterdir()) == kept
    assert (partial_dir(sweep) / "chunk-0-8.0123456789abcdef.npz").read_bytes() == b"a sweep's chunk"
    with batch_job(out, resume=True, force=False, what="boundary search") as store:
        assert store.get("round-1", "0" * 16)["x"].tolist() == [0, 1, 2]
    assert not partial_dir(out).exists()


def test_a_damaged_chunk_is_set_aside_and_counted_as_not_done(tmp_path):
    """A chunk whose bytes no longer match the hash in its name is renamed *.damaged, its rows not done (the sweep
    computes them again; end to end, after a real kill: test_crash_safety.py, slow tier)."""
    cfg = make_config({"lam": [0.0, 0.5, 1.0], "delay_ms": [0.0, 20.0], "freq_hz": [1000.0], "duty": [1.0]})
    out = tmp_path / "x.h5"
    store = ChunkStore(out, cfg, resume=False, force=False, backend="native", robot=get_robot("leg"))
    try:
        store.write_chunk(0, 3, {"final_height_m": np.full(3, 0.3, np.float32)}, {})
        store.write_chunk(3, 6, {"final_height_m": np.full(3, 0.31, np.float32)}, {})
    finally:
        store.close()
    first = sorted(partial_dir(out).glob("chunk-*.npz"))[0]
    data = bytearray(first.read_bytes())
    data[len(data) // 2] ^= 0xFF
    first.write_bytes(bytes(data))
    store = ChunkStore(out, cfg, resume=True, force=False, backend="native", robot=get_robot("leg"))
    try:
        assert store.done.tolist() == [False] * 3 + [True] * 3
        assert store.damaged == 1 and first.with_name(first.name + ".damaged").is_file()
        metrics, _ = store.read_all()
        assert metrics["final_height_m"][3:].tolist() == pytest.approx([0.31] * 3)
    finally:
        store.close()
