"""The simulated studio (paper Sect. 4, virtually): a rig, an actor with known shape and
dynamic detail, its motions, calibration footage and ground truth."""
