//! QGroundControl `.plan` files (JSON, `fileType` "Plan", version 1).
//!
//! Layout as QGC writes it: `mission.items` of `SimpleItem`s (command,
//! frame, seven `params` with latitude/longitude/altitude in 5..7, NaN as
//! `null`) and `ComplexItem`s (Survey, CorridorScan, ... whose generated
//! items QGC saves in `TransectStyleComplexItem.Items`);
//! `mission.plannedHomePosition` `[lat, lon, alt]`; `geoFence` version 2
//! with `polygons`, `circles` and `breachReturn`; `rallyPoints.points`.
//!
//! Reading expands complex items into their saved simple items, so the
//! mission is exactly what QGC would upload. What the format cannot hold:
//! an item's `current` flag (read as 0) and the home item's parameters
//! (the home is written as a position and read back as [`super::home_item`]).

use serde_json::{json, Map, Value};

use super::{f32_to_json, xy_from_f64, xy_to_f64, FormatError, PlanFile};
use crate::geo::Geo;
use crate::item::{cmd, frame, MissionItem, MissionPlan, MissionType};
use crate::survey::area::{point_in_ring, GeoArea, GeoPolygon};

/// QGC's `firmwareType` for ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA).
const FIRMWARE_ARDUPILOT: u64 = 3;
/// QGC's `vehicleType` for a surface boat (MAV_TYPE_SURFACE_BOAT).
const VEHICLE_SURFACE_BOAT: u64 = 11;

/// Parse a `.plan` file.
pub fn from_str(text: &str) -> Result<PlanFile, FormatError> {
    let root: Value = serde_json::from_str(text)?;
    let root = root
        .as_object()
        .ok_or_else(|| FormatError::schema("a .plan file is a JSON object"))?;
    match root.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        other => {
            return Err(FormatError::schema(format!(
                "fileType is {other:?}, a .plan file has \"Plan\""
            )))
        }
    }
    let mission = root
        .get("mission")
        .and_then(Value::as_object)
        .ok_or_else(|| FormatError::schema("missing \"mission\" object"))?;
    let home = mission
        .get("plannedHomePosition")
        .ok_or_else(|| FormatError::schema("mission: missing \"plannedHomePosition\""))?;
    let home = position(home, "mission.plannedHomePosition", true)?;
    let items = mission
        .get("items")
        .and_then(Value::as_array)
        .ok_or_else(|| FormatError::schema("mission: missing \"items\" array"))?;

    let mut out = vec![super::home_item(home)];
    let mut survey_polygons = Vec::new();
    for (i, item) in items.iter().enumerate() {
        let at = format!("mission.items[{i}]");
        let obj = item
            .as_object()
            .ok_or_else(|| FormatError::schema(format!("{at}: not an object")))?;
        match obj.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => out.push(simple_item(obj, &at)?),
            Some("ComplexItem") => {
                let kind = obj
                    .get("complexItemType")
                    .and_then(Value::as_str)
                    .unwrap_or("?");
                let saved = obj
                    .get("TransectStyleComplexItem")
                    .and_then(|t| t.get("Items"))
                    .and_then(Value::as_array)
                    .ok_or_else(|| {
                        FormatError::schema(format!(
                            "{at}: complex item \"{kind}\" has no TransectStyleComplexItem.Items \
                             (save it again with a current QGroundControl)"
                        ))
                    })?;
                for (j, s) in saved.iter().enumerate() {
                    let at = format!("{at}.TransectStyleComplexItem.Items[{j}]");
                    let s = s
                        .as_object()
                        .ok_or_else(|| FormatError::schema(format!("{at}: not an object")))?;
                    out.push(simple_item(s, &at)?);
                }
                if kind == "survey" {
                    if let Some(p) = obj.get("polygon") {
                        let exterior = latlon_ring(p, &format!("{at}.polygon"))?;
                        if exterior.is_empty() {
                            return Err(FormatError::schema(format!(
                                "{at}.polygon: a survey item without its area"
                            )));
                        }
                        survey_polygons.push(GeoPolygon {
                            exterior,
                            holes: vec![],
                        });
                    }
                }
            }
            other => {
                return Err(FormatError::schema(format!(
                    "{at}: unknown item type {other:?} (expected SimpleItem or ComplexItem)"
                )))
            }
        }
    }
    let mut mission_plan = MissionPlan::new(out);
    mission_plan.renumber();

    let fence = match root.get("geoFence") {
        Some(f) => read_fence(f)?,
        None => MissionPlan::default(),
    };
    let rally = match root.get("rallyPoints") {
        Some(r) => read_rally(r)?,
        None => MissionPlan::default(),
    };
    let area = if !survey_polygons.is_empty() {
        Some(GeoArea {
            polygons: survey_polygons,
        })
    } else {
        area_from_fence(&fence)
    };
    Ok(PlanFile {
        mission: mission_plan,
        fence,
        rally,
        area,
        cruise_speed_m_s: mission.get("cruiseSpeed").and_then(Value::as_f64),
    })
}

/// Render a `.plan` file. Item 0 of the mission is the home position;
/// a plan without items gets the area's first vertex (or 0, 0) as home.
pub fn to_string(p: &PlanFile) -> Result<String, FormatError> {
    let home = match p.mission.items.first() {
        Some(h) => {
            if !frame::is_global(h.frame) {
                return Err(FormatError::schema(
                    "mission item 0 must be the home position in a global frame",
                ));
            }
            let home = [
                xy_to_f64(h.x, h.frame),
                xy_to_f64(h.y, h.frame),
                f32_to_json(h.z),
            ];
            // The reader takes the home only as a position (a NaN altitude
            // would be written as null): refuse here what it would refuse.
            Geo::checked(home[0], home[1], home[2]).map_err(|e| {
                FormatError::schema(format!("mission item 0 (home) is not a position: {e}"))
            })?;
            home
        }
        None => {
            let g = p
                .area
                .as_ref()
                .and_then(|a| a.polygons.first())
                .and_then(|p| p.exterior.first())
                .copied()
                .unwrap_or_default();
            [g.lat_deg, g.lon_deg, 0.0]
        }
    };
    let mut items = Vec::new();
    for (i, it) in p.mission.items.iter().enumerate().skip(1) {
        items.push(write_simple_item(it, i)?);
    }
    let root = json!({
        "fileType": "Plan",
        "geoFence": write_fence(&p.fence)?,
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": p.cruise_speed_m_s.unwrap_or(2.0),
            "firmwareType": FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 1,
            "items": items,
            "plannedHomePosition": home,
            "vehicleType": VEHICLE_SURFACE_BOAT,
            "version": 2
        },
        "rallyPoints": write_rally(&p.rally)?,
        "version": 1
    });
    Ok(serde_json::to_string_pretty(&root)? + "\n")
}

fn num_or_null(v: &Value, at: &str) -> Result<f64, FormatError> {
    match v {
        Value::Null => Ok(f64::NAN),
        Value::Number(n) => Ok(n.as_f64().unwrap_or(f64::NAN)),
        other => Err(FormatError::schema(format!(
            "{at}: {other} is not a number"
        ))),
    }
}

fn simple_item(obj: &Map<String, Value>, at: &str) -> Result<MissionItem, FormatError> {
    let uint = |key: &str, max: u64| -> Result<u64, FormatError> {
        let v = obj
            .get(key)
            .ok_or_else(|| FormatError::schema(format!("{at}: missing \"{key}\"")))?;
        v.as_u64()
            .filter(|&n| n <= max)
            .ok_or_else(|| FormatError::schema(format!("{at}: \"{key}\" is {v}, not 0..={max}")))
    };
    let command = uint("command", u16::MAX as u64)? as u16;
    let frame_no = uint("frame", u8::MAX as u64)? as u8;
    let params = obj
        .get("params")
        .and_then(Value::as_array)
        .filter(|a| a.len() == 7)
        .ok_or_else(|| FormatError::schema(format!("{at}: \"params\" must be an array of 7")))?;
    let p: Vec<f64> = params
        .iter()
        .enumerate()
        .map(|(k, v)| num_or_null(v, &format!("{at}.params[{k}]")))
        .collect::<Result<_, _>>()?;
    let autocontinue = match obj.get("autoContinue") {
        None => 1,
        Some(Value::Bool(b)) => *b as u8,
        Some(v) => {
            return Err(FormatError::schema(format!(
                "{at}: \"autoContinue\" is {v}, not true/false"
            )))
        }
    };
    // A null coordinate (a command with no position) is stored as 0.
    let xy = |v: f64, what: &str| -> Result<i32, FormatError> {
        if v.is_nan() {
            return Ok(0);
        }
        xy_from_f64(v, frame_no, what).map_err(|m| FormatError::schema(format!("{at}: {m}")))
    };
    Ok(MissionItem {
        seq: 0,
        frame: frame_no,
        command,
        current: 0,
        autocontinue,
        param1: p[0] as f32,
        param2: p[1] as f32,
        param3: p[2] as f32,
        param4: p[3] as f32,
        x: xy(p[4], "latitude (params[4])")?,
        y: xy(p[5], "longitude (params[5])")?,
        z: p[6] as f32,
        mission_type: MissionType::Mission,
    })
}

fn param_json(v: f32, what: &str, index: usize) -> Result<Value, FormatError> {
    if v.is_nan() {
        Ok(Value::Null)
    } else if v.is_infinite() {
        Err(FormatError::schema(format!(
            "mission item {index}: {what} is infinite, which a .plan file cannot hold"
        )))
    } else {
        Ok(json!(f32_to_json(v)))
    }
}

fn write_simple_item(it: &MissionItem, index: usize) -> Result<Value, FormatError> {
    let params = [
        param_json(it.param1, "param1", index)?,
        param_json(it.param2, "param2", index)?,
        param_json(it.param3, "param3", index)?,
        param_json(it.param4, "param4", index)?,
        json!(xy_to_f64(it.x, it.frame)),
        json!(xy_to_f64(it.y, it.frame)),
        param_json(it.z, "z", index)?,
    ];
    let mut obj = json!({
        "autoContinue": it.autocontinue != 0,
        "command": it.command,
        "doJumpId": index,
        "frame": it.frame,
        "params": params,
        "type": "SimpleItem"
    });
    // QGC also records the altitude and its mode for positioned items.
    let mode = match it.frame {
        frame::GLOBAL_RELATIVE_ALT => Some(1),
        frame::GLOBAL => Some(2),
        frame::GLOBAL_TERRAIN_ALT => Some(4),
        _ => None,
    };
    if let (Some(mode), Some(o)) = (mode, obj.as_object_mut()) {
        o.insert("AMSLAltAboveTerrain".into(), Value::Null);
        o.insert("Altitude".into(), params[6].clone());
        o.insert("AltitudeMode".into(), json!(mode));
    }
    Ok(obj)
}

/// `[lat, lon]` or `[lat, lon, alt]`.
fn position(v: &Value, at: &str, with_alt: bool) -> Result<Geo, FormatError> {
    let a = v.as_array().filter(|a| a.len() >= 2).ok_or_else(|| {
        FormatError::schema(format!(
            "{at}: expected [lat, lon{}]",
            if with_alt { ", alt" } else { "" }
        ))
    })?;
    let f = |k: usize| -> Result<f64, FormatError> {
        a.get(k)
            .and_then(Value::as_f64)
            .ok_or_else(|| FormatError::schema(format!("{at}[{k}] is not a number")))
    };
    let alt = if with_alt && a.len() > 2 { f(2)? } else { 0.0 };
    Geo::checked(f(0)?, f(1)?, alt).map_err(|e| FormatError::schema(format!("{at}: {e}")))
}

fn latlon_ring(v: &Value, at: &str) -> Result<Vec<Geo>, FormatError> {
    v.as_array()
        .ok_or_else(|| FormatError::schema(format!("{at}: expected an array of [lat, lon]")))?
        .iter()
        .enumerate()
        .map(|(k, p)| position(p, &format!("{at}[{k}]"), false))
        .collect()
}

fn fence_item(command: u16, g: Geo, param1: f32, frame_no: u8) -> MissionItem {
    let (x, y) = g.to_e7();
    MissionItem {
        seq: 0,
        frame: frame_no,
        command,
        current: 0,
        autocontinue: 1,
        param1,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: g.alt_m as f32,
        mission_type: MissionType::Fence,
    }
}

fn read_fence(v: &Value) -> Result<MissionPlan, FormatError> {
    let mut items = Vec::new();
    if let Some(polys) = v.get("polygons").and_then(Value::as_array) {
        for (i, p) in polys.iter().enumerate() {
            let at = format!("geoFence.polygons[{i}]");
            let ring = latlon_ring(
                p.get("polygon")
                    .ok_or_else(|| FormatError::schema(format!("{at}: missing \"polygon\"")))?,
                &format!("{at}.polygon"),
            )?;
            let inclusion = p.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
            let command = if inclusion {
                cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            } else {
                cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            };
            for g in &ring {
                items.push(fence_item(command, *g, ring.len() as f32, frame::GLOBAL));
            }
        }
    }
    if let Some(circles) = v.get("circles").and_then(Value::as_array) {
        for (i, c) in circles.iter().enumerate() {
            let at = format!("geoFence.circles[{i}]");
            let circle = c
                .get("circle")
                .ok_or_else(|| FormatError::schema(format!("{at}: missing \"circle\"")))?;
            let center = position(
                circle
                    .get("center")
                    .ok_or_else(|| FormatError::schema(format!("{at}: missing \"center\"")))?,
                &format!("{at}.circle.center"),
                false,
            )?;
            let radius = circle
                .get("radius")
                .and_then(Value::as_f64)
                // Carried as a float32 (param1): one that becomes 0 or inf
                // there could not be written back.
                .filter(|r| *r as f32 > 0.0 && (*r as f32).is_finite())
                .ok_or_else(|| {
                    FormatError::schema(format!("{at}: radius must be a positive number"))
                })?;
            let inclusion = c.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
            let command = if inclusion {
                cmd::NAV_FENCE_CIRCLE_INCLUSION
            } else {
                cmd::NAV_FENCE_CIRCLE_EXCLUSION
            };
            items.push(fence_item(command, center, radius as f32, frame::GLOBAL));
        }
    }
    if let Some(r) = v.get("breachReturn") {
        let g = position(r, "geoFence.breachReturn", true)?;
        items.push(fence_item(
            cmd::NAV_FENCE_RETURN_POINT,
            g,
            0.0,
            frame::GLOBAL_RELATIVE_ALT,
        ));
    }
    let mut plan = MissionPlan::new(items);
    plan.renumber();
    Ok(plan)
}

fn item_latlon(it: &MissionItem) -> [f64; 2] {
    [
        xy_to_f64(it.x, frame::GLOBAL),
        xy_to_f64(it.y, frame::GLOBAL),
    ]
}

fn write_fence(fence: &MissionPlan) -> Result<Value, FormatError> {
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut breach = None;
    let items = &fence.items;
    let mut i = 0;
    while i < items.len() {
        let it = &items[i];
        match it.command {
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = it.param1 as usize;
                if n < 3 || it.param1.fract() != 0.0 || i + n > items.len() {
                    return Err(FormatError::schema(format!(
                        "fence item {i}: polygon vertex count {} is not a whole number >= 3 \
                         within the plan",
                        it.param1
                    )));
                }
                let ring = &items[i..i + n];
                if ring
                    .iter()
                    .any(|v| v.command != it.command || v.param1 != it.param1)
                {
                    return Err(FormatError::schema(format!(
                        "fence items {i}..{}: a polygon's vertices must share command and count",
                        i + n
                    )));
                }
                polygons.push(json!({
                    "inclusion": it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    "polygon": ring.iter().map(item_latlon).collect::<Vec<_>>(),
                    "version": 1
                }));
                i += n;
                continue;
            }
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                circles.push(json!({
                    "circle": { "center": item_latlon(it), "radius": f32_to_json(it.param1) },
                    "inclusion": it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION,
                    "version": 1
                }));
            }
            cmd::NAV_FENCE_RETURN_POINT => {
                let [lat, lon] = item_latlon(it);
                breach = Some(json!([lat, lon, f32_to_json(it.z)]));
            }
            other => {
                return Err(FormatError::schema(format!(
                    "fence item {i}: command {other} is not a fence command"
                )))
            }
        }
        i += 1;
    }
    let mut v = json!({ "circles": circles, "polygons": polygons, "version": 2 });
    if let (Some(b), Some(o)) = (breach, v.as_object_mut()) {
        o.insert("breachReturn".into(), b);
    }
    Ok(v)
}

fn read_rally(v: &Value) -> Result<MissionPlan, FormatError> {
    let mut items = Vec::new();
    if let Some(points) = v.get("points").and_then(Value::as_array) {
        for (i, p) in points.iter().enumerate() {
            let g = position(p, &format!("rallyPoints.points[{i}]"), true)?;
            let mut it = fence_item(cmd::NAV_RALLY_POINT, g, 0.0, frame::GLOBAL_RELATIVE_ALT);
            it.mission_type = MissionType::Rally;
            items.push(it);
        }
    }
    let mut plan = MissionPlan::new(items);
    plan.renumber();
    Ok(plan)
}

fn write_rally(rally: &MissionPlan) -> Result<Value, FormatError> {
    let mut points = Vec::new();
    for (i, it) in rally.items.iter().enumerate() {
        if it.command != cmd::NAV_RALLY_POINT {
            return Err(FormatError::schema(format!(
                "rally item {i}: command {} is not NAV_RALLY_POINT",
                it.command
            )));
        }
        let [lat, lon] = item_latlon(it);
        points.push(json!([lat, lon, f32_to_json(it.z)]));
    }
    Ok(json!({ "points": points, "version": 2 }))
}

/// The area a fence describes: inclusion polygons as exteriors, exclusion
/// polygons inside one of them as its holes.
fn area_from_fence(fence: &MissionPlan) -> Option<GeoArea> {
    let mut inclusions: Vec<GeoPolygon> = Vec::new();
    let mut exclusions: Vec<Vec<Geo>> = Vec::new();
    let items = &fence.items;
    let mut i = 0;
    while i < items.len() {
        let it = &items[i];
        let n = it.param1 as usize;
        let polygon = matches!(
            it.command,
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        );
        if polygon && n >= 3 && i + n <= items.len() {
            let ring: Vec<Geo> = items[i..i + n]
                .iter()
                .map(|v| Geo::from_e7(v.x, v.y, 0.0))
                .collect();
            if it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION {
                inclusions.push(GeoPolygon {
                    exterior: ring,
                    holes: vec![],
                });
            } else {
                exclusions.push(ring);
            }
            i += n;
        } else {
            i += 1;
        }
    }
    let key = |g: &Geo| [g.lon_deg, g.lat_deg];
    for hole in exclusions {
        let inside = inclusions.iter_mut().find(|p| {
            let ring: Vec<[f64; 2]> = p.exterior.iter().map(key).collect();
            point_in_ring(key(&hole[0]), &ring)
        });
        if let Some(p) = inside {
            p.holes.push(hole);
        }
    }
    (!inclusions.is_empty()).then_some(GeoArea {
        polygons: inclusions,
    })
}
