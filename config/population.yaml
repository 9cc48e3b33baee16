# The population of `finger-tap population`: which muscle and finger properties vary from subject to subject,
# over what range, and on whose authority. Read by finger_tap/population/space.py (docs/POPULATION.md).
#
# Each entry under `parameters` is one sampled factor:
#   range         [low, high], in `unit`: SALib's bounds (uniform, logunif, triang) or truncation (truncnorm)
#   distribution  uniform (default) | logunif | triang (with `peak`, 0-1 of the range) | truncnorm (`mean`, `sd`)
#   reference     the value at which the plant is the paper's (the factor applied is value / reference)
#   scales        the plant parameters (dotted names of config/finger.yaml) multiplied by value / reference
#   source        where the range comes from (required)
# musculotendon_path: `follows` keeps each path at theta = 0 at L_opt + l_s (MODEL.md's geometry rule: fibres at
# optimal length and tendons at slack in the neutral posture, for every subject); `fixed` keeps the base plant's path
# length, so varying L_opt or l_s also moves the fibres' operating point.
musculotendon_path: follows
parameters:
  specific_tension:
    unit: N/cm^2
    range: [15, 100]
    reference: 50
    scales: [flexor.max_isometric_force, extensor.max_isometric_force]
    source: "values reported in the paper's references (15, 22.5, 19-30, 35, 70, 100 N/cm^2: Shourijeh et al. 2017,
      assumption 1); the paper picks 50. PCSA fixed (Table 1), so both F_max scale together"
  optimal_fiber_length:
    unit: "x 0.178 m"
    range: [0.8, 1.2]
    reference: 1
    scales: [flexor.optimal_fiber_length, extensor.optimal_fiber_length]
    source: "paper Table 2 gives one L_opt (0.178 m) for both muscles and no spread: +-20 % is finger_tap's choice"
  tendon_slack_length:
    unit: "x 0.15 m"
    range: [0.8, 1.2]
    reference: 1
    scales: [flexor.tendon_slack_length, extensor.tendon_slack_length]
    source: "0.15 m is finger_tap's choice (MODEL.md, the paper gives none); +-20 % likewise. It sets the tendon's
      compliance: its stretch at F_max is eps0 l_s"
  moment_arm:
    unit: "x 10 mm"
    range: [0.8, 1.2]
    reference: 1
    scales: [flexor.moment_arm, extensor.moment_arm]
    source: "paper: both 10 mm, from the dimensions of the MCP joint (Unsworth and Alexander 1979); +-20 % for joint
      size is finger_tap's choice (both arms scale with the joint)"
  activation_time_constant:
    unit: s
    range: [0.010, 0.020]
    reference: 0.015
    scales: [muscle.activation_time_constant]
    source: "Thelen 2003: 15 ms (young and older adults); +-5 ms is finger_tap's choice"
  deactivation_time_constant:
    unit: s
    range: [0.040, 0.060]
    reference: 0.050
    scales: [muscle.deactivation_time_constant]
    source: "Thelen 2003: 50 ms young, 60 ms older adults; 40 ms, the same step below, is finger_tap's choice"
  max_contraction_velocity:
    unit: "L_opt/s"
    range: [8, 12]
    reference: 10
    scales: [muscle.max_contraction_velocity]
    source: "Thelen 2003: 10 L_opt/s young, 8 older adults; 12, the same step above, is finger_tap's choice"
  finger_mass_and_inertia:
    unit: "x 0.065 kg, 5.9e-4 kg m^2"
    range: [0.7, 1.3]
    reference: 1
    scales: [finger.mass, finger.inertia]
    source: "paper Table 2 (from Buchner and Hemami 1988) and its 50 % what-if case; +-30 % for hand size is
      finger_tap's choice (mass and inertia scale together, as in the paper's case)"
# Others judged material, off by default (the 8 above give the 90-subject Morris run of issue 13). Uncomment to add:
#  extensor_strength:      # the extensor saturates first: its own F_max (its PCSA) apart from the flexor's
#    unit: "x 102.5 N"
#    range: [0.7, 1.3]
#    reference: 1
#    scales: [extensor.max_isometric_force]
#    source: "finger_tap's choice: PCSA of EDC and EIP (Table 1, from Keir 1995) +-30 %"
#  tendon_strain_at_max_force:
#    unit: ""
#    range: [0.033, 0.05]
#    reference: 0.04
#    scales: [muscle.tendon_strain_at_max_force]
#    source: "Thelen 2003 uses 0.04 (0.033 is the value of Zajac 1989's tendon); 0.05 is finger_tap's choice"
