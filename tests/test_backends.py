"""The backends by themselves: which one a machine gets and what it reports (the engines against MuJoCo C and the
plain-Python oracle: test_rollout.py)."""

import pytest

from mjxsweep.core.config import ConfigError
from mjxsweep.engine import select
from mjxsweep.engine.backends import simulator_name


def test_auto_is_mujoco_c_on_a_cpu_and_names_its_precision():
    machine = select("cpu")
    assert machine.backend == "native" and machine.platform == "cpu"
    assert simulator_name("native") == "MuJoCo C (float64)" and simulator_name("mjx").startswith("MJX (float")


@pytest.mark.parametrize("kw,fragment", [({"backend": "bullet"}, "backend: 'bullet' is not one of"),
                                         ({"n_devices": 0}, "n_devices: 0 is out of range"),
                                         ({"n_devices": 99}, "n_devices: 99 is out of range")])
def test_a_bad_machine_is_one_config_error_naming_the_field(kw, fragment):
    with pytest.raises(ConfigError, match=fragment):
        select("cpu", **kw)
