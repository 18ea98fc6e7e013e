//! stub
#![allow(missing_docs)]
use std::path::PathBuf;
#[derive(Debug, Clone)]
pub struct SysfsConfig {
    pub root: PathBuf,
}
#[derive(Debug, thiserror::Error)]
pub enum SysfsError {
    #[error("x {0}")]
    Missing(PathBuf),
}
pub struct SysfsPlant;
