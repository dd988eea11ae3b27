//! The integration tests, in one binary (one link): values derived by hand from the chapter,
//! the conformance cases, invariances, bad input, loads, quality, trust at every scale, and
//! the command line.

mod common;

mod bad_input;
mod check;
mod cli;
mod conformance;
mod draw;
mod friction;
mod geometry;
mod input_subset;
mod invariance;
mod loads;
mod quality;
mod scripting;
mod solver;
mod textbook;
mod trust;
