//! bench placeholder
use std::path::Path;
pub struct BenchRow;
pub fn run_bench(_quick: bool, _out_dir: &Path) -> Result<Vec<BenchRow>, String> { Ok(vec![]) }
