"""Hardware bridge of the MMAM graph: frame protocol, bridge node, rig emulator."""
