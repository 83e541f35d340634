"""config/loop_host.yaml is config/rig_host.yaml's loop in one node, and valid."""

import yaml

from mmam_common.rig.params import default_config_dir
from mmam_loop_host.loop_core import loop_settings
from mmam_loop_host.node_params import loop_host_section


def test_loop_host_yaml_is_rig_host_yaml_nested_and_valid():
    config = default_config_dir()
    rig_host = yaml.safe_load((config / "rig_host.yaml").read_text())
    document = yaml.safe_load((config / "loop_host.yaml").read_text())
    parts = {name: {k: v for k, v in section["ros__parameters"].items() if k != "use_sim_time"}
             for name, section in rig_host.items()}
    assert document == {"loop_host": {"ros__parameters": loop_host_section(parts)}}
    defaults = yaml.safe_load((config / "nodes.yaml").read_text())
    section = loop_host_section(parts, defaults=defaults)
    loop_settings({part: section[part] for part in ("bridge", "estimator", "controller")})
