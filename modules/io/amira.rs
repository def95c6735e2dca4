//! stub
use super::common::Parsed;
use super::error::IoError;
use std::path::Path;
pub(crate) fn parse(path: &Path) -> Result<Parsed, IoError> { Err(IoError::unsupported(path, "todo")) }
