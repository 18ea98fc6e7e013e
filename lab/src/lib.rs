//! ASTREA's lab, the binary `astrea-lab`: the paper's experiments run as the real processes
//! (the controller alone against the controller plus a supervisor, over iceoryx2), in parallel
//! and resumable, turned into statistics, `report.md` and figures.
//!
//! Users reach it through the launcher: `astrea experiment`, `astrea report` and `astrea demo`
//! are handed over to `astrea-lab` with `exec`, arguments untouched, as `git foo` is to
//! `git-foo`. It is its own crate so that `astrea`, the payload's process supervisor, stays
//! small: the progress bars ([`exec`]), statistics ([`collect`]), report ([`report`]) and
//! plotting ([`figures`]) live here, not in the process that has to outlive every crash. The
//! files a run records are read through the `run-record` crate, which the controller writes
//! them with.
//!
//! [`cli`] is the command line, [`experiment`] one experiment from arguments to files, [`spec`]
//! the scenarios and the run keys, [`calibrate`] the choice of procedure v2 on the baseline arm.
#![deny(missing_docs)]

pub mod calibrate;
pub mod claim;
pub mod cli;
pub mod collect;
pub mod compare;
pub mod dose;
pub mod exec;
pub mod experiment;
pub mod family;
pub mod figures;
pub mod headroom;
pub mod learners;
pub mod paired;
pub mod paired_table;
pub mod policies;
pub mod report;
pub mod spec;
pub mod sweep;
