"""The sweep end to end on a small grid: verdicts, the reference, recompilation, divergence."""


import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.core.config import make_config
from mjxsweep.core.metrics import Status
from mjxsweep.engine._mjx import mjx
from mjxsweep.core.grid import points
from mjxsweep.robots import get_robot
from mjxsweep.engine.backends import prepare, run_params, simulate_chunk
from mjxsweep.engine import run_sweep


def grid_metric(result, name):
    return result.metrics[name].reshape(result.config.grid_shape)


def test_reference_lands_and_settles(small_sweep):
    ref = small_sweep.reference
    assert ref["status"] == Status.OK
    assert 0.30 <= ref["final_height_m"] <= 0.33
    assert ref["peak_compression"] == pytest.approx(0.10, abs=0.005)  # the calibration target
    assert ref["settling_time_s"] < 0.7


def test_paper_verdicts_on_small_grid(small_sweep):
    viable = grid_metric(small_sweep, "viable")
    lam = list(small_sweep.config.lam)
    delay = list(small_sweep.config.delay_ms)
    f1k = list(small_sweep.config.freq_hz).index(1000.0)
    # λ = 1 always lands; λ = 0 with no delay at 1 kHz lands; λ = 0 with 50 ms at 1 kHz does not
    assert viable[lam.index(1.0)].all()
    assert viable[lam.index(0.0), delay.index(0.0), f1k, -1]
    assert not viable[lam.index(0.0), delay.index(50.0), f1k, -1]


def test_lambda_one_is_the_same_everywhere(small_sweep):
    final = grid_metric(small_sweep, "final_height_m")[-1]
    settle = grid_metric(small_sweep, "settling_time_s")[-1]
    # Identical physics; XLA may vectorise batch rows differently, so allow float32 rounding (µm, one step).
    assert np.ptp(final) < 1e-5 and np.ptp(settle) <= 1.5e-3
    assert final.flat[0] == pytest.approx(small_sweep.reference["final_height_m"])


def test_status_is_consistent_with_metrics(small_sweep, small_config):
    status = small_sweep.metrics["status"]
    viable = small_sweep.metrics["viable"]
    np.testing.assert_array_equal(viable, status == Status.OK)
    fell = small_sweep.metrics["final_height_m"] < small_config.min_final_height_m
    assert np.all(status[fell] == Status.FELL)
    slow = (small_sweep.metrics["settling_time_s"] > small_config.max_settling_s) & ~fell
    assert np.all(status[slow] == Status.NOT_SETTLED)
    assert np.all(small_sweep.metrics["motor_energy_j"][small_sweep.metrics["status"] >= 0] >= 0)


@pytest.mark.slow
def test_same_size_grid_does_not_recompile(small_config, monkeypatch):
    import mjxsweep.engine.backends as sweep_module

    traces = []
    real = sweep_module.rollout
    monkeypatch.setattr(sweep_module, "rollout", lambda *a: traces.append(1) or real(*a))  # runs only when tracing
    first = make_config({**small_config.to_dict(), "duration_s": 0.7})  # a shape no other test compiles
    run_sweep(first, backend="mjx", progress=False)
    assert traces, "the counter must see the first trace"
    n = len(traces)
    # other values, as many distinct simulations (19: both grids have λ = 1 and a 1 kHz rate, see grid.run_starts)
    other = make_config({**first.to_dict(), "lam": [0.1, 0.6, 1.0], "delay_ms": [5.0, 15.0, 35.0],
                         "freq_hz": [100.0, 1000.0]})
    res = run_sweep(other, backend="mjx", progress=False)
    assert len(traces) == n, "a second grid of the same size was traced (and compiled) again"
    assert res.metrics["viable"].shape == (36,)


@pytest.mark.slow  # the MJX compile; the same check on MuJoCo C runs by default (below)
def test_diverging_configuration_is_frozen_and_isolated():
    import mujoco

    config = make_config({"duration_s": 0.5})
    sim = prepare(config, get_robot("leg"), history_len=128)
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos0
    mujoco.mj_forward(sim.mj_model, d)
    model, data0 = mjx.put_model(sim.mj_model), mjx.put_data(sim.mj_model, d)
    base = run_params(config, points(config, lam=[0.5, 0.2, 0.8], delay_ms=[2, 3, 0], freq_hz=[1000, 500, 250],
                                     duty=[1, 0.5, 0.5], drop_height_m=0.425, k_total=config.k_total[0]))
    poisoned = base._replace(k_passive=base.k_passive.at[1].set(jnp.nan))
    clean = simulate_chunk(model, data0, base, sim.spec)
    bad = simulate_chunk(model, data0, poisoned, sim.spec)
    assert int(bad.acc.diverged_step[1]) >= 0 and int(clean.acc.diverged_step[1]) == -1
    assert np.all(np.isfinite(np.asarray(bad.heights)))  # frozen at the last finite state, never NaN
    for i in (0, 2):  # the neighbours are bit-identical to a run without the bad configuration
        np.testing.assert_array_equal(np.asarray(bad.heights[i]), np.asarray(clean.heights[i]))
        assert int(bad.acc.diverged_step[i]) == -1


def test_a_diverging_configuration_on_mujoco_c_is_frozen_and_isolated():
    """The same poisoned row on the native backend: flagged, finite, its neighbours untouched."""
    from mjxsweep.engine.native import NativeBackend

    config = make_config({"duration_s": 0.3})
    sim = prepare(config, get_robot("leg"), history_len=128, native=True)
    grid = points(config, lam=[0.5, 0.2, 0.8], delay_ms=[2, 3, 0], freq_hz=[1000, 500, 250], duty=[1, 0.5, 0.5],
                  drop_height_m=0.425, k_total=config.k_total[0])
    base = run_params(config, grid)
    poisoned = base._replace(k_passive=base.k_passive.at[1].set(jnp.nan))
    backend = NativeBackend(sim.mj_model, sim.qpos0, sim.spec)
    clean, bad = backend(base, grid), backend(poisoned, grid)
    assert int(bad.acc.diverged_step[1]) >= 0 and int(clean.acc.diverged_step[1]) == -1
    assert np.all(np.isfinite(bad.heights))
    for i in (0, 2):
        np.testing.assert_array_equal(bad.heights[i], clean.heights[i])
        assert int(bad.acc.diverged_step[i]) == -1


@pytest.mark.parametrize("backend", ["native", pytest.param("mjx", marks=pytest.mark.slow)])
def test_same_inputs_same_outputs(small_sweep, small_config, backend, request):
    first = small_sweep if backend == "native" else request.getfixturevalue("small_sweep_mjx")
    again = run_sweep(small_config, backend=backend, progress=False)
    for k, v in first.metrics.items():
        np.testing.assert_array_equal(v, again.metrics[k], err_msg=k)


def test_identical_neighbours_form_runs():
    from mjxsweep.core.grid import flat_grid, run_starts

    assert len(run_starts(flat_grid(make_config({})))) == 3901  # paper grid: 4725 configurations
    # one (λ, delay) block: 1 kHz has one window whatever the duty; 250 Hz windows 1, 2, 4 steps; 0.3 and 0.25 round alike
    cfg = make_config({"lam": [0.5, 1.0], "delay_ms": [0.0, 10.0], "freq_hz": [250.0, 1000.0],
                       "duty": [0.25, 0.3, 0.5, 1.0]})
    starts = run_starts(flat_grid(cfg))
    assert list(starts[:6]) == [0, 2, 3, 4, 8, 10]
    assert starts[-1] == 16 and len(starts) == 2 * 4 + 1  # λ = 1: the motor is off, one run for its 16
    assert list(run_starts(flat_grid(cfg), 3, 6)) == [3, 4]  # a shard starts a run at its first configuration


@pytest.mark.parametrize("backend", ["native", pytest.param("mjx", marks=pytest.mark.slow)])
def test_dedupe_gives_the_same_metrics_as_simulating_everything(small_config, backend):
    deduped = run_sweep(small_config, backend=backend, progress=False)
    full = run_sweep(small_config, backend=backend, progress=False, dedupe=False)
    assert full.timings["n_simulated"] == small_config.n_configs + 1
    assert deduped.timings["n_simulated"] == 20  # 19 distinct + the reference
    for k, v in full.metrics.items():
        # float32 sums over the run (energy, RMS) round differently in programs of another batch size
        np.testing.assert_allclose(deduped.metrics[k], v, rtol=1e-5, atol=1e-7, err_msg=k)
    assert set(full.trajectories) == set(deduped.trajectories)
    for f, traj in full.trajectories.items():
        np.testing.assert_allclose(deduped.trajectories[f], traj, atol=1e-6)  # float32, as above (measured 1.8e-7)


@pytest.mark.slow
def test_program_cache_skips_tracing_on_a_rerun(small_config, tmp_path, monkeypatch):
    import jax

    import mjxsweep.engine.backends as sweep_module

    pytest.importorskip("flatbuffers")
    traces = []
    real = sweep_module.rollout
    monkeypatch.setattr(sweep_module, "rollout", lambda *a: traces.append(1) or real(*a))  # runs only when tracing
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        cfg = make_config({**small_config.to_dict(), "duration_s": 0.4, "final_window_s": 0.1})
        first = run_sweep(cfg, backend="mjx", progress=False)
        assert len(traces) == 1 and len(list((tmp_path / "mjxsweep-programs").glob("leg-rollout-*"))) == 1
        again = run_sweep(cfg, backend="mjx", progress=False)
        assert len(traces) == 1, "the exported program was not reused"
        other = run_sweep(make_config({**cfg.to_dict(), "duration_s": 0.5}), backend="mjx", progress=False)
        assert len(traces) == 2  # another horizon is another program
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
    for k, v in first.metrics.items():
        np.testing.assert_array_equal(again.metrics[k], v, err_msg=k)
    assert other.metrics["viable"].shape == first.metrics["viable"].shape


def test_more_references_than_kept_trajectories_per_chunk(tmp_path):
    """A swept model can need thousands of λ = 1 references (one per drop height here); only the first
    MAX_REF_TRAJ keep a trajectory, and every reference is stored and scores its configurations."""
    from mjxsweep.storage.results import read_results
    from mjxsweep.engine import sweep_to_file
    from mjxsweep.engine.sweep import MAX_REF_TRAJ
    cfg = make_config({"lam": [0.5, 1.0], "delay_ms": [0.0], "freq_hz": [1000.0], "duty": [1.0], "duration_s": 0.3,
                       "final_window_s": 0.1, "drop_height_m": [round(0.43 + 0.002 * i, 4) for i in range(70)]})
    sweep_to_file(cfg, tmp_path / "refs.h5", backend="native", progress=False)
    data = read_results(tmp_path / "refs.h5")
    ref = data["reference"]["all"]
    assert ref["heights"].shape[0] == MAX_REF_TRAJ and ref["metrics"]["final_height_m"].shape == (70,)
    np.testing.assert_array_equal(data["metrics"]["final_height_m"][:, 1, 0, 0, 0], ref["metrics"]["final_height_m"])
