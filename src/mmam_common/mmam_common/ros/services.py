"""Service names of the MMAM graph, in one place (relative, like the topics in ``topics``)."""

BRIDGE_ARM = "mmam/bridge/arm"
"""std_srvs/Trigger: ask the hardware bridge to enable the amplifiers (it checks the rig first:
docs/hardware_protocol.md "The bridge")."""

BRIDGE_ESTOP = "mmam/bridge/estop"
"""std_srvs/Trigger: disarm the hardware bridge at once."""
