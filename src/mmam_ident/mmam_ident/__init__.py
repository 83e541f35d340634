"""PRBS identification experiments and ARX/ARMAX/OE identification of the rig's unmeasured parameters (Section 4)."""
