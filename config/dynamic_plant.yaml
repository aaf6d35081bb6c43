# The dynamic plant's physical parameters (omni_base.sim.dynamics.DynamicPlantConfig), SI units,
# at their defaults: a 12 V gear-motor base of the paper's size (sources in docs/design.md,
# "Default parameters"). Copy this file, change what your robot differs in (any key may be left
# out: it keeps its default) and give it to the coupled twin:
#   python -m omni_base.drivers.simavr_board --plant dynamic --plant-params my_robot.yaml
# or single values as options: --plant-param mass_kg=20. docs/firmware-sim.md has the details.
# The motor's and drive train's keys (armature_resistance_ohm ... static_friction_nm, marked
# "per wheel" below) take one number, meaning all three wheels, or a list of three, one per
# wheel (wheel 1 first), e.g. a worn wheel 3:
#   coulomb_friction_nm: [0.05, 0.05, 0.1]    or    --plant-param coulomb_friction_nm=0.05,0.05,0.1
# The motor board's settings (loop rate, gains, wheel-speed clamp, encoder) are not here: on the
# twin the firmware decides them.
mass_kg: 10.0                          # kg, the whole base
yaw_inertia_kg_m2: 0.4                 # kg·m² about the vertical axis
supply_voltage_v: 12.0                 # V at the H-bridges
armature_resistance_ohm: 4.0           # Ω; per wheel
armature_inductance_h: 0.0025          # H (neglected by the model: τ_e = L/R is 0.6 ms); per wheel
torque_constant_nm_per_a: 0.0127       # N·m/A, motor side; per wheel
back_emf_v_s_per_rad: 0.0127           # V·s/rad, motor side; per wheel
gear_ratio: 30.0                       # motor turns per wheel turn; per wheel
rotor_inertia_kg_m2: 3.0e-6            # kg·m², motor side; per wheel
wheel_inertia_kg_m2: 3.75e-4           # kg·m², one wheel about its axle; per wheel
viscous_friction_nm_s_per_rad: 0.001   # N·m·s/rad at the wheel shaft; per wheel
coulomb_friction_nm: 0.05              # N·m at the wheel shaft, while turning; per wheel
static_friction_nm: 0.08               # N·m breakaway at rest (>= coulomb_friction_nm); per wheel
floor_friction_coefficient: 1.5       # μ of the wheels on the floor (assumed: soft rubber rollers
                                       # on a clean dry floor; hard rubber on tile ~0.7, plastic
                                       # rollers 0.3-0.5, a dusty or wet floor 0.2-0.4);
                                       # .inf: rigid traction, the model without slip
traction_slip_speed_m_s: 0.001         # m/s of slip over which the contact goes from rolling to
                                       # sliding (the tanh's width; assumed, docs/dynamics.md)
substep_s: 0.001                       # s, the integrator's substep
