"""The serial link to the robot's microcontroller: frames, codec, bridge."""
