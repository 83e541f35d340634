"""The rig's domain, pure (numpy only, no rclpy): units, parameters, validation, plausibility, stamps, the time rule."""

from __future__ import annotations

from mmam_common.rig.loop_params import (
    INPUT_DEPTH_MAX,
    input_depth_spec,
    max_ahead_periods_spec,
)
from mmam_common.rig.params import (
    AMPLIFIERS,
    RigParameters,
    default_config_dir,
    default_rig_file,
    load_rig_document,
    load_rig_parameters,
    rig_from_paper_units,
)
from mmam_common.rig.plausibility import (
    FRAMES,
    SENSOR_FIELDS,
    InputLimits,
    limits_from_document,
    load_input_limits,
)
from mmam_common.rig.stamps import (
    NS_PER_S,
    MutableStamp,
    StampLike,
    ns_to_s,
    ns_to_sec_nsec,
    s_to_ns,
    set_stamp,
    stamp_to_ns,
)
from mmam_common.rig.time_rule import (
    MAX_AHEAD_PERIODS,
    RESYNC_SAMPLES,
    WALL_CLOCK_MAX_AHEAD_PERIODS,
    ClockVerdict,
    StampRule,
    TimeVerdict,
    clock_verdict,
)
from mmam_common.rig.units import (
    INCH_M,
    OUNCE_FORCE_N,
    POUND_FORCE_N,
    POUND_MASS_KG,
    STANDARD_GRAVITY_MPS2,
    UNIT_TO_SI,
    from_si,
    to_si,
)
from mmam_common.rig.validation import (
    ParameterError,
    ParamSpec,
    check_finite,
    check_number,
    validate_values,
)

__all__ = [
    "AMPLIFIERS",
    "ClockVerdict",
    "FRAMES",
    "INCH_M",
    "INPUT_DEPTH_MAX",
    "InputLimits",
    "MAX_AHEAD_PERIODS",
    "MutableStamp",
    "NS_PER_S",
    "OUNCE_FORCE_N",
    "POUND_FORCE_N",
    "POUND_MASS_KG",
    "ParamSpec",
    "ParameterError",
    "RESYNC_SAMPLES",
    "RigParameters",
    "SENSOR_FIELDS",
    "STANDARD_GRAVITY_MPS2",
    "StampLike",
    "StampRule",
    "TimeVerdict",
    "UNIT_TO_SI",
    "WALL_CLOCK_MAX_AHEAD_PERIODS",
    "check_finite",
    "check_number",
    "clock_verdict",
    "default_config_dir",
    "default_rig_file",
    "from_si",
    "input_depth_spec",
    "limits_from_document",
    "load_input_limits",
    "load_rig_document",
    "load_rig_parameters",
    "max_ahead_periods_spec",
    "ns_to_s",
    "ns_to_sec_nsec",
    "rig_from_paper_units",
    "s_to_ns",
    "set_stamp",
    "stamp_to_ns",
    "to_si",
    "validate_values",
]
