//! The dataflow core: modules, registry, network, evaluator.

mod derived;
mod evaluator;
mod module;
mod network;
mod registry;
mod value;

pub use derived::*;
pub use evaluator::*;
pub use module::*;
pub use network::*;
pub use registry::*;
pub use value::*;
