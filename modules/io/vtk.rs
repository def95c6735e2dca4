//! stub
use super::common::Parsed;
use super::error::IoError;
use std::path::Path;
pub(crate) fn parse_legacy(path: &Path) -> Result<Parsed, IoError> { Err(IoError::unsupported(path, "todo")) }
pub(crate) fn parse_vti(path: &Path) -> Result<Parsed, IoError> { Err(IoError::unsupported(path, "todo")) }
