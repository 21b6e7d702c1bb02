//! The program as a user meets it: the commands, their outputs and their refusals of bad input,
//! checkpoints and interruption, the studies (sweep, tradeoff, calibrate) and the analysis.

#[path = "../common/mod.rs"]
mod common;

mod analysis;
mod bad_input;
mod calibrate;
mod checkpoint;
mod commands;
mod interrupt;
mod parser_fuzz;
mod sweep;
mod tradeoff;
