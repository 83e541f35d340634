"""config/nodes.yaml repeats every node's ParamSpec defaults: they must agree."""

import pytest
import yaml

from mmam_common.rig.params import default_config_dir
from mmam_common.rig.validation import validate_values
from mmam_controller.controller_node import CONTROLLER_PARAMS
from mmam_estimator.estimator_node import ESTIMATOR_PARAMS
from mmam_plant_sim.accelerometer_node import ACCEL_PARAMS
from mmam_plant_sim.node_params import BEAM_VIEW_PARAMS
from mmam_plant_sim.plant_node import PLANT_PARAMS
from mmam_plant_sim.vision_node import VISION_PARAMS

SECTIONS = {
    "plant": PLANT_PARAMS,
    "accelerometer": ACCEL_PARAMS,
    "vision": VISION_PARAMS,
    "beam_view": BEAM_VIEW_PARAMS,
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


def test_rig_host_yaml_is_what_run_rig_runs_and_valid():
    from mmam_bridge.node_params import BRIDGE_PARAMS
    from mmam_experiments.case import node_parameters, paper_case
    from mmam_experiments.runners.run_rig import LOOP_NODES

    document = yaml.safe_load((default_config_dir() / "rig_host.yaml").read_text())
    assert set(document) == set(LOOP_NODES)
    wall = node_parameters(paper_case("mmam"), separate_processes=True, bag_dir="bag", wall_clock=True)
    specs = {**SECTIONS, "bridge": BRIDGE_PARAMS}
    for node, section in document.items():
        values = dict(section["ros__parameters"])
        assert values.pop("use_sim_time") is False
        validate_values(specs[node], values)  # raises on a name or value the node would refuse
        for name, value in values.items():
            if node in wall:
                assert wall[node].get(name, value) == value, (node, name)
    assert document["bridge"]["ros__parameters"]["input_depth"] == document["controller"]["ros__parameters"]["input_depth"]
