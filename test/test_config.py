"""config/nodes.yaml repeats every node's ParamSpec defaults: they must agree."""

import pytest
import yaml

from mmam_common.params import default_config_dir, validate_values
from mmam_controller.controller_node import CONTROLLER_PARAMS
from mmam_estimator.estimator_node import ESTIMATOR_PARAMS
from mmam_plant_sim.accelerometer_node import ACCEL_PARAMS
from mmam_plant_sim.plant_node import PLANT_PARAMS
from mmam_plant_sim.vision_node import VISION_PARAMS

SECTIONS = {
    "plant": PLANT_PARAMS,
    "accelerometer": ACCEL_PARAMS,
    "vision": VISION_PARAMS,
    "estimator": ESTIMATOR_PARAMS,
    "controller": CONTROLLER_PARAMS,
}


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_nodes_yaml_matches_the_param_specs(section):
    document = yaml.safe_load((default_config_dir() / "nodes.yaml").read_text())
    specs = SECTIONS[section]
    values = document[section]["ros__parameters"]
    assert set(values) == {s.name for s in specs}
    assert validate_values(specs, values) == {s.name: s.default for s in specs}
