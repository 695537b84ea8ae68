"""Robot arms: kinematics written once for NumPy and CasADi, URDF loading, models with published
parameters and limits, and camera mountings (eye-in-hand, eye-to-hand)."""
