# finger_tap model parameters, in ROS 2 parameter-file format.
# Every node and the `finger-tap` CLI read this file (`--params`, or
# `--ros-args --params-file config/finger.yaml`). Nested maps give the dotted
# parameter names (finger.inertia, flexor.max_isometric_force, ...).
# SI units throughout. Sources: Shourijeh, Sharif Razavian & McPhee, J. Comput.
# Nonlinear Dyn. 12:051009 (2017), Table 2 ("paper"); Thelen, J. Biomech. Eng.
# 125:70-77 (2003) as implemented by OpenSim 4.6 Thelen2003Muscle ("Thelen");
# finger_tap's own stated choices ("ours", see docs/MODEL.md).
/**:
  ros__parameters:
    finger:
      inertia: 5.9e-4          # kg m^2, composite moment of inertia about the MCP joint (paper)
      mass: 0.065              # kg, finger mass (paper)
      com_distance: 0.044      # m, MCP joint to centre of mass (paper)
      gravity: 9.81            # m/s^2
    flexor:
      max_isometric_force: 310.5          # N, 6.21 cm^2 PCSA x 50 N/cm^2 (paper)
      optimal_fiber_length: 0.178         # m (paper)
      tendon_slack_length: 0.15           # m (ours)
      musculotendon_length_at_zero: 0.328 # m, path length at theta = 0: L_opt + l_s (ours)
      moment_arm: 0.01                    # m, constant (paper)
    extensor:
      max_isometric_force: 102.5          # N, 2.05 cm^2 PCSA x 50 N/cm^2 (paper)
      optimal_fiber_length: 0.178         # m (paper)
      tendon_slack_length: 0.15           # m (ours)
      musculotendon_length_at_zero: 0.328 # m (ours)
      moment_arm: 0.01                    # m, constant (paper)
    muscle:
      activation_time_constant: 0.015     # s, t1 (Thelen)
      deactivation_time_constant: 0.050   # s, t2 (Thelen)
      minimum_activation: 0.01            # activation floor a_min, dimensionless (OpenSim)
      max_contraction_velocity: 10.0      # optimal fibre lengths per second (Thelen)
      tendon_strain_at_max_force: 0.04    # eps0, tendon strain at F_max (Thelen)
      passive_strain_at_max_force: 0.6    # eps0m, fibre strain at F_max passive (Thelen, young)
      active_shape: 0.45                  # gamma, active force-length width (Thelen)
      passive_shape: 5.0                  # k_pe, passive exponential shape (Thelen)
      force_velocity_shape: 0.25          # Af, force-velocity curvature (Thelen)
      max_lengthening_force: 1.4          # Flen, normalized asymptotic eccentric force (Thelen)
    task:
      frequency: 2.0           # Hz, tapping frequency f_d of theta_d = A sin(2 pi f_d t)
      amplitude: 0.31          # rad, A (about 18 deg, paper)
      cycles: 3                # N, simulated cycles (paper)
      effort_weight: 0.1       # mu in J = mu J1 + (1 - mu) J2 (paper)
      fourier_order: 7         # order of the excitation Fourier series (paper)
    simulation:
      time_step: 5.0e-4        # s, largest fixed RK4 step (ours; see docs/MODEL.md, "Integrator")
