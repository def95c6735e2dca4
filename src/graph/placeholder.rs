//! Placeholder nodes: a node whose module type this build does not know (a project saved by
//! a newer voxflow, or with a plugin that is not here), or of a known type whose params are
//! of a newer `type_version` than this build's module (no migration goes forward: the
//! project loader inserts those as placeholders too, under their type id). It keeps its type
//! id, type version and params text so that saving writes them back unchanged; it never
//! runs, and nodes downstream of it are blocked with the reason ([`placeholder_reason`]).
//! Its ports are unknown (a newer version may have others), so links to and from it are
//! kept by port name without type checks (see [`super::Network::connect`]).

use std::any::Any;

use super::module::{ParamError, Params};

/// The params of a placeholder node: the saved text, verbatim.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlaceholderParams {
    /// The `type_version` the file gave, written back as is.
    pub type_version: u32,
    /// The params' RON text as it stood in the file (trimmed, CRLF line ends as LF, as
    /// voxflow writes the rest of the file), written back byte for byte.
    pub text: String,
}

impl Params for PlaceholderParams {
    /// The saved text, unchanged.
    fn to_ron(&self) -> String {
        self.text.clone()
    }
    /// `null`: a placeholder has no editable params (their schema is unknown).
    fn to_json(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    fn clone_box(&self) -> Box<dyn Params> {
        Box::new(self.clone())
    }
    fn eq_dyn(&self, other: &dyn Params) -> bool {
        other.as_any().downcast_ref::<Self>() == Some(self)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

/// Why a placeholder does not run (its status, and the reason downstream nodes give).
pub fn unknown_type_message(type_id: &str) -> String {
    format!("unknown module type `{type_id}` (saved by a newer voxflow?)")
}

/// Why a placeholder does not run: its params are of a newer type version than the module
/// this build has (`current`, when the type is known), else its type is unknown.
pub fn placeholder_reason(type_id: &str, saved_version: u32, current: Option<u32>) -> String {
    match current {
        Some(current) => newer_version_message(saved_version, current),
        None => unknown_type_message(type_id),
    }
}

/// A known module's params of a newer `type_version` than this build reads.
pub fn newer_version_message(saved_version: u32, current: u32) -> String {
    format!(
        "params are type_version {saved_version}, newer than this voxflow's {current} (saved by a \
         newer voxflow?)"
    )
}
