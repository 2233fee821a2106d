//! Decision (paper 2.4): grasp type, size and wrist angle from the fitted primitive.
