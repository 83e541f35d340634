# The rig's physical parameters, kept once, in the paper's units.
#
# Every entry is {value, unit, source}. `unit` is a key of mmam_common.rig.units.UNIT_TO_SI,
# which holds every conversion factor of the project in one place. The loader
# (mmam_common.rig.params.load_rig_parameters) converts to SI and validates each value.
#
# table1 / table2: the seed paper's Tables 1 and 2, as printed (values marked * in the
#   paper were identified, not measured).
# choices: values the paper does not give or gives inconsistently; each one is argued in
#   docs/parameters.md with the equation number it concerns.
# sensors: the measuring ranges behind the plausibility limits of every measured input
#   (mmam_common.rig.plausibility, docs/reliability.md); the paper gives none of them, so each
#   is an assumption, argued in docs/parameters.md.
table1:
  R1:   {value: 4.0,        unit: ohm,              source: "Table 1, coil resistance"}
  Ke1:  {value: 0.061441,   unit: V/(in/s),         source: "Table 1*, back-EMF constant"}
  Kt1:  {value: 0.54376,    unit: lbf/A,            source: "Table 1*, force constant"}
  K1:   {value: 0.68771,    unit: lbf/in,           source: "Table 1*, flexure spring constant"}
  B1:   {value: 1.8082e-2,  unit: lbf/(in/s),       source: "Table 1*, flexure damping constant"}
  m_c:  {value: 0.6614,     unit: lbm,              source: "Table 1, proof-mass (permanent magnet) mass"}
  L:    {value: 29.0,       unit: in,               source: "Table 1, beam length (text says 28.5 in: docs/parameters.md)"}
  m:    {value: 1.8338e-2,  unit: lbm/in,           source: "Table 1, beam mass per unit length"}
  M:    {value: 0.4852,     unit: lbm,              source: "Table 1, concentrated tip mass (coil, housing, accelerometer)"}
table2:
  R2:   {value: 8.2,        unit: ohm,              source: "Table 2, motor armature resistance"}
  Ke2:  {value: 0.0388,     unit: V/(rad/s),        source: "Table 2, motor back-EMF constant"}
  Kt2:  {value: 0.50,       unit: ozf*in/A,         source: "Table 2, motor torque constant (unit misprinted in the seed)"}
  r:    {value: 1.5,        unit: in,               source: "Table 2, chain sprocket radius"}
  I:    {value: 2.4414e-4,  unit: in^4,             source: "Table 2, beam area moment of inertia (1.5 x 0.125 in)"}
  E:    {value: 10.5e+6,    unit: lbf/in^2,         source: "Table 2, Young's modulus of aluminium"}
  N:    {value: 76.4385,    unit: "1",              source: "Table 2, overall reduction motor -> sprocket (text: gearbox 65.5:1)"}
  J:    {value: 9.5206e-4,  unit: ozf*in*s^2,       source: "Table 2*, moment of inertia on the motor axis"}
choices:
  B2:              {value: 1.0e-5,  unit: N*m/(rad/s), source: "missing from Table 2 (Eq. 10): chosen, docs/parameters.md"}
  modal_damping:   {value: 0.01,    unit: "1",         source: "beam modal damping ratio, not in the seed (Eq. 7 is undamped)"}
  stroke_limit:    {value: 0.18,    unit: in,          source: "Section 6.2: proof-mass working range +/-0.18 in"}
  amp_limit_coil:  {value: 10.0,    unit: V,           source: "Section 3.2: +/-10 V amplifier"}
  amp_limit_base:  {value: 10.0,    unit: V,           source: "Section 3.2: +/-10 V amplifier"}
  coulomb_friction: {value: 0.2,    unit: lbf,         source: "slide Coulomb friction, chosen (Section 6.1 blames stiction)"}
  stiction:        {value: 0.3,     unit: lbf,         source: "slide breakaway force, chosen (Section 6.1)"}
  backlash:        {value: 0.002,   unit: in,          source: "chain-drive total backlash at the slide, chosen (Section 3.2)"}
  dead_zone:       {value: 0.3,     unit: V,           source: "base amplifier/motor dead zone, chosen (Section 6.1)"}
  amplifier:       {value: voltage, unit: "1",      source: "voltage (Fig. 3, Eqs. 9-12) or current (Section 2: current-controlled); docs/model.md Amplifiers"}
  # Current amplifier only, optional (Tables 1-2 give neither; docs/model.md "Amplifiers"):
  #   coil_transconductance / base_transconductance {unit: A/V}: default 1/R1, 1/R2 (the stall
  #     current of a volt: the same force per volt at rest as the voltage amplifier);
  #   coil_current_limit / base_current_limit {unit: A}: default amp_limit / R (the current the
  #     +/-10 V drives through R at stall).
sensors:
  slide_travel:    {value: 12.0,    unit: in,          source: "slide half-travel +/-12 in, assumed (Fig. 1 shows an x-y table, no travel given)"}
  accel_range:     {value: 50.0,    unit: g,           source: "accelerometer range +/-50 g, assumed (Section 5: piezoresistive; only C1 = 386.4 (in/s^2)/g given)"}
  vision_field:    {value: 6.0,     unit: in,          source: "camera field +/-6 in about the rest position of the tip, assumed (Section 5: landmark tracking, no field given)"}
  limit_margin:    {value: 0.25,    unit: "1",         source: "readings accepted up to 25 % beyond each physical limit (calibration, end-stop compliance), chosen"}
