//! The `astrea` launcher: owns the lifetimes of ASTREA's processes (ARCHITECTURE.md, invariant
//! 5) and stays small enough to outlive whatever crashes: it links neither libtorch nor
//! llama.cpp (invariant 6), and hands commands that need them to the other binaries.
#![deny(missing_docs)]

pub mod child;
pub mod cli;
pub mod demo;
