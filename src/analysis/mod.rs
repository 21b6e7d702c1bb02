//! Analyses of a run's samples: steady-state detection of the stirrer torque.

pub mod steady;
