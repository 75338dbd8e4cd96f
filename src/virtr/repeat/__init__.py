"""The repeat: the closed loop in the twin (sensor -> localize -> control -> actuation) and
teach-and-repeat replays of recorded real scans. Heavy modules are imported on use."""
