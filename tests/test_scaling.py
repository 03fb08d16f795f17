"""`mjxsweep scaling`: the animal-delay law, its CLI, the geometrically scaled leg (the shipped leg at 0.6 kg; every
quantity with its stated exponent; the λ = 1 drop keeps its compression) and one tiny scaling sweep end to end."""

import json
import math

import mujoco
import numpy as np
import pytest

from mjxsweep.studies.calibration import drop_reference
from mjxsweep.cli.commands import main
from mjxsweep.core.config import ConfigError
from mjxsweep.analysis.link import leg_pendulum
from mjxsweep.robots import get_robot, robot_config
from mjxsweep.robots.scaled_leg import REFERENCE_MASS_KG, scaled_leg
from mjxsweep.studies.scaling import animal_delay_s, make_scaling, parse_masses, read_scaling

XML_REL = 5e-6  # scaled model quantities: MuJoCo's XML writer (MjSpec.to_xml) keeps 6 significant digits


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("scaled_models")


# ------------------------------------------------------------------------------------------------ the law


def test_law_gives_the_papers_delays():
    assert animal_delay_s(0.6) == pytest.approx(0.031 * 0.6**0.21, rel=1e-12)
    assert round(animal_delay_s(0.6) * 1e3) == 28 and round(animal_delay_s(2.0) * 1e3) == 36
    assert abs(animal_delay_s(0.6) * 1e3 - 27) < 1 and abs(animal_delay_s(2.0) * 1e3 - 35) < 1  # the paper's 27, 35
    assert animal_delay_s(1.0) == pytest.approx(0.031)
    np.testing.assert_allclose(animal_delay_s([0.6, 2.0]), [animal_delay_s(0.6), animal_delay_s(2.0)])


def test_json_output(capsys):
    assert main(["scaling", "--json", "--mass-kg", "0.6,2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"mass_kg", "delay_s"} and out["mass_kg"] == [0.6, 2.0]
    assert out["delay_s"] == pytest.approx([animal_delay_s(0.6), animal_delay_s(2.0)])
    assert parse_masses("log:0.1:100:4") == (0.1, 1.0, 10.0, 100.0)
    assert main(["scaling"]) == 0 and "27.8" in capsys.readouterr().out  # the default table holds the 0.6 kg leg


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "heavy"])
def test_bad_mass_is_one_config_error_naming_the_field(bad):
    with pytest.raises(ConfigError, match=r"^mass_kg: "):
        animal_delay_s(bad)
    with pytest.raises(ConfigError, match=r"^mass_kg: "):
        scaled_leg(bad)


@pytest.mark.parametrize("spec", ["0,1", "nan", "-2", "log:0:1:3", "log:1:0.1:3", "1,1", "kg"])
def test_bad_mass_spec_on_the_command_line(spec, capsys):
    with pytest.raises(ConfigError, match=r"^mass_kg: "):
        parse_masses(spec)
    assert main(["scaling", f"--mass-kg={spec}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjxsweep: error: mass_kg: ") and "\n" not in err


def test_sweep_refuses_masses_outside_the_scaled_legs_range_before_compiling(model_dir, capsys):
    with pytest.raises(ConfigError, match=r"^mass_kg: 1000.0 is out of range; allowed: 0.01 .. 250 kg"):
        make_scaling((0.6, 1000.0), model_dir=model_dir)
    assert main(["scaling", "--tol", "0.1"]) == 2  # a search flag without --sweep is an error, not ignored
    assert capsys.readouterr().err.strip() == "mjxsweep: error: sweep: --tol applies only with --sweep"


# ------------------------------------------------------------------------------------------------ the scaled leg


def _arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    return {k: getattr(m, k) for k in dir(m) if not k.startswith("_") and isinstance(getattr(m, k), np.ndarray)}


def test_reference_mass_is_the_shipped_leg(model_dir):
    ref = scaled_leg(REFERENCE_MASS_KG, model_dir)
    shipped, scaled = _arrays(get_robot("leg").load()), _arrays(ref.load())
    assert set(shipped) == set(scaled)
    different = [k for k in shipped if shipped[k].shape != scaled[k].shape or not np.array_equal(shipped[k], scaled[k])]
    assert different == []  # every model array bit for bit (masses, inertias, geometry, damping, solref, solimp, ...)
    a, b = get_robot("leg").load().opt, ref.load().opt
    for f in ("timestep", "iterations", "ls_iterations", "solver", "cone", "integrator", "jacobian"):
        assert getattr(a, f) == getattr(b, f), f
    cfg = robot_config({}, ref)
    assert cfg.robot == "leg" and cfg.model == str(ref.mjcf_path())
    assert cfg.to_dict() | {"model": ""} == robot_config({}, "leg").to_dict()  # the same config but for the file


@pytest.mark.parametrize("mass", [0.05, 2.0, 50.0])
def test_quantities_scale_with_their_stated_exponents(mass, model_dir):
    mu = mass / REFERENCE_MASS_KG
    s = mu ** (1 / 3)
    ref, big = get_robot("leg").load(), scaled_leg(mass, model_dir).load()
    approx = lambda x: pytest.approx(x, rel=XML_REL, abs=1e-15)
    assert big.body_mass == approx(ref.body_mass * mu)
    assert big.body_subtreemass[0] == pytest.approx(mass, rel=XML_REL)
    assert big.body_inertia == approx(ref.body_inertia * mu * s**2)  # mass × length²
    assert big.body_pos == approx(ref.body_pos * s) and big.body_ipos == approx(ref.body_ipos * s)
    assert big.geom_size[1:] == approx(ref.geom_size[1:] * s)  # the floor plane's size is drawn, not simulated
    hinges = ref.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    assert big.dof_damping[hinges] == approx(ref.dof_damping[hinges] * mu * s**1.5)  # B ∝ √(K I)
    assert big.jnt_range[hinges] == approx(ref.jnt_range[hinges])  # angles stay
    assert big.pair_solref[:, 0] == approx(ref.pair_solref[:, 0] * s**0.5)  # time constants ∝ L^(1/2)
    assert big.pair_solimp[:, 2] == approx(ref.pair_solimp[:, 2] * s)  # the contact's width is a distance
    assert big.eq_solref[:, 0] == approx(ref.eq_solref[:, 0] * s**0.5)
    assert big.opt.timestep == ref.opt.timestep  # not scaled (delays and periods are whole 1 ms steps)
    c0, c = robot_config({}, "leg"), robot_config({}, scaled_leg(mass, model_dir))
    assert c.k_total[0] == approx(c0.k_total[0] * mu * s)  # K ∝ M L: the same peak angle
    assert c.torque_limit_nm == approx(c0.torque_limit_nm * mu * s)  # saturates at the same angle
    assert c.drop_height_m[0] == approx(c0.drop_height_m[0] * s) and c.min_final_height_m == approx(0.3 * s)
    for f in ("duration_s", "max_settling_s", "final_window_s"):
        assert getattr(c, f) == approx(getattr(c0, f) * s**0.5)
    assert c.knee_rest_deg == c0.knee_rest_deg and c.settle_band == c0.settle_band
    p0, p = leg_pendulum(c0), leg_pendulum(c)
    assert p.inertia == pytest.approx(p0.inertia * mu * s**2, rel=2 * XML_REL)
    assert p.mgl == pytest.approx(p0.mgl * mu * s, rel=2 * XML_REL)
    omega = lambda q: math.sqrt((q.k_total + q.mgl) / q.inertia)
    zeta = lambda q: q.damping / (2 * math.sqrt((q.k_total + q.mgl) * q.inertia))
    assert omega(p) == pytest.approx(omega(p0) / s**0.5, rel=2 * XML_REL)  # ω_n ∝ L^(-1/2)
    assert zeta(p) == pytest.approx(zeta(p0), rel=2 * XML_REL)  # the damping ratio stays
    # the point of the rules: the λ = 1 drop compresses the leg by the same fraction (0.10 at 0.6 kg); only the
    # unscaled 1 ms step differs (0.098 at 0.01 kg ... 0.102 at 100 kg)
    assert drop_reference(c.knee_rest_deg, c)["peak_compression"] == pytest.approx(0.10, abs=0.003)


def test_generated_model_is_named_by_content(model_dir):
    a, b = scaled_leg(2.0, model_dir).mjcf_path(), scaled_leg(2.0, model_dir).mjcf_path()
    assert a == b and a.parent == model_dir and "2kg" in a.name
    assert scaled_leg(3.0, model_dir).mjcf_path() != a
    assert "mass 2 kg" in a.read_text().splitlines()[0]


# ------------------------------------------------------------------------------------------------ end to end


def test_tiny_scaling_sweep_end_to_end(tmp_path, model_dir, capsys, monkeypatch):
    """Two masses × 1 kHz at tol 0.1 (11 lattice values, all pre-scanned: one native batch per mass), through the
    CLI: the file, its mass axis, delays from the law, the figure."""
    monkeypatch.setenv("MJXSWEEP_CACHE_DIR", "off")  # no persistent JAX cache outside the test (native needs none)
    out = tmp_path / "scaling.h5"
    assert main(["scaling", "--sweep", "--mass-kg", "0.1,1", "--freq-hz", "1000", "--tol", "0.1", "--prescan", "11",
                 "--backend", "native", "--device", "cpu", "--model-dir", str(model_dir), "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    data = read_scaling(out)
    assert data["axes"]["mass_kg"].tolist() == [0.1, 1.0] and data["axes"]["freq_hz"].tolist() == [1000.0]
    star = data["lam_star"][:, 0, 0]
    assert data["lam_star"].shape == (2, 1, 1) and np.isfinite(star).all() and ((star >= 0) & (star <= 1)).all()
    np.testing.assert_allclose(star, np.round(star, 10))  # lattice values of step 0.1
    assert summary["lam_star"] == [[[float(v)]] for v in star]
    np.testing.assert_allclose(data["delay_law_s"], animal_delay_s([0.1, 1.0]))
    np.testing.assert_allclose(data["delay_s"], np.round(animal_delay_s([0.1, 1.0]) * 1e3) * 1e-3)
    np.testing.assert_allclose(data["delay_omega_n"], data["delay_s"] * data["omega_n_rad_s"])
    assert data["omega_n_rad_s"][1] < data["omega_n_rad_s"][0]  # the heavier leg is slower (∝ M^(-1/6))
    assert star[1] >= star[0]  # the heavier leg needs at least as much passive stiffness (as on the doc grid)
    assert (tmp_path / "scaling_lam_star.png").stat().st_size > 10_000 and summary["figure"].endswith(".png")
    assert data["attrs"]["format"] == "mjxsweep.scaling/1" and json.loads(data["attrs"]["configs"])[1]["model"]
    assert not (tmp_path / "scaling.h5.partial").exists()
