//! Survey planning: from an area to run lines and turns a boat can sail.

pub mod area;
