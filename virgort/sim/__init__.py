"""The simulated plant: ball kinematics, tumble model, magnetometer, obstacles."""
