"""The robot side: the arm's model, force/torque processing, contact rendering, admittance and
impedance control, teleoperation, drivers and safety. Knows nothing of tasks."""
