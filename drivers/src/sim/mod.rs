//! Simulators: the D435 depth camera, the scenes of the paper, the virtual hand pose.
