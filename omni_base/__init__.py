"""omni_base: kinematics, control and drivers for a three-wheel omnidirectional base."""
