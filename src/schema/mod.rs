//! JSON Schemas (draft 2020-12) of what `grasp` reads and writes, for editors and
//! pipelines: `grasp schema input` and `grasp schema report` print them.

/// A grasp file or JSON Lines record (format version 1), unknown keys refused.
pub const INPUT: &str = include_str!("input.json");

/// A report line or an error record (schema version 2).
pub const REPORT: &str = include_str!("report.json");
