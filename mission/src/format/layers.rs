//! What a survey picture or map layer shows, in WGS84.

use crate::geo::Geo;
use crate::survey::area::GeoArea;

/// Geometry layers of a plan for maps and pictures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Layers {
    /// The survey area, holes included.
    pub area: Option<GeoArea>,
    /// Run lines, each a start and an end.
    pub lines: Vec<[Geo; 2]>,
    /// Turn and transit pieces between run lines, each a polyline.
    pub turns: Vec<Vec<Geo>>,
    /// Whole paths, named: the boat's (or the virtual leader's) and, for a
    /// formation, each boat's.
    pub paths: Vec<(String, Vec<Geo>)>,
    /// Where the survey starts.
    pub start: Option<Geo>,
}

impl Layers {
    /// The layers a plan file alone gives: its area and the path through
    /// its positioned mission items after home.
    pub fn from_plan(p: &super::PlanFile) -> Self {
        let path: Vec<Geo> = p
            .mission
            .items
            .iter()
            .skip(1)
            .filter_map(|i| i.global_position())
            .collect();
        Self {
            area: p.area.clone(),
            start: path.first().copied(),
            paths: if path.is_empty() {
                vec![]
            } else {
                vec![("mission".to_string(), path)]
            },
            ..Self::default()
        }
    }
}
