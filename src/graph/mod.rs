//! The dataflow core: modules, registry, network, evaluator.

mod derived;
mod evaluator;
pub mod meta;
mod module;
mod network;
mod placeholder;
mod registry;
mod value;

pub use derived::*;
pub use evaluator::*;
pub use meta::{ParamKind, ParamMeta};
pub use module::*;
pub use network::*;
pub use placeholder::*;
pub use registry::*;
pub use value::*;
