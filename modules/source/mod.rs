//! Sources: modules that make fields.
pub mod analytic;
