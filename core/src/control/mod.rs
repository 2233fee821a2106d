//! Control (paper 2.2, 3.1): proportional control of wrist and aperture, and the mode machine.
