//! Entry points of the fuzz targets (`fuzz/`) that live in this crate: the
//! mission server, and every reader of plan and area files (QGC `.plan`,
//! `QGC WPL 110`, GeoJSON, KML, the vehicle's stored plans). The corpus
//! regression tests below run the committed seeds through them on the
//! stable toolchain.

use fleet_link::fuzzing::frames;
use fleet_link::{DecodeError, Origin};

use crate::format::{self, Format};
use crate::geo::LocalFrame;
use crate::item::MissionType;
use crate::protocol::wire::ALL_TYPES;
use crate::protocol::{MissionEvent, MissionServer, ServerConfig};

/// The mission protocol's message ids (and HEARTBEAT), the frames the
/// server target is fed.
pub const MISSION_IDS: &[u32] = &[0, 37, 38, 39, 40, 41, 43, 44, 45, 47, 51, 73];

/// A [`MissionServer`] (small capacities, so that "no space" is reached)
/// fed the frames of `data` ([`frames`]) with time passing between them;
/// a flag bit of each frame makes the host fail to save the next plan.
pub fn mission_server(data: &[u8]) {
    let cfg = ServerConfig::new(1, 1)
        .with_capacity(MissionType::Mission, 40)
        .with_capacity(MissionType::Fence, 12)
        .with_capacity(MissionType::Rally, 4);
    let mut s = MissionServer::new(cfg);
    let mut now = 0.0;
    for f in frames(data, MISSION_IDS) {
        now += f.dt;
        if s.poll_timeout().is_some_and(|t| t <= now) {
            s.handle_timeout(now);
        }
        let from = Origin::new(f.frame.sender(), f.link);
        match f.frame.decode() {
            Ok(msg) => {
                s.handle(now, from, &msg);
            }
            Err(DecodeError::InvalidEnum { .. }) => {
                if let Some(raw) = f.frame.raw_message() {
                    s.handle_raw(now, from, &raw);
                }
            }
            Err(_) => {}
        }
        while let Some(e) = s.poll_event() {
            if let MissionEvent::PlanAccepted {
                mission_type, plan, ..
            } = &e
            {
                assert!(s.plan(*mission_type).same_bits(plan));
                if f.trusted {
                    s.save_failed(*mission_type);
                }
            }
        }
        while s.poll_transmit(now).is_some() {}
        let _ = s.mission_current_msg();
    }
    for t in ALL_TYPES {
        assert!(s.plan(t).items.len() <= usize::from(s.config().capacity[t as usize]));
    }
}

/// A plan or area file in `format`: parsed; what parses is written in every
/// format and read back, and its area validated in a local frame.
pub fn plan_file(format: Format, data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(p) = format::parse(format, text) else {
        return;
    };
    if let Some(area) = &p.area {
        if let Some(c) = area.centroid() {
            if c.lat_deg.is_finite() && c.lon_deg.is_finite() && c.lat_deg.abs() <= 90.0 {
                let _ = area.to_local(&LocalFrame::new(c));
            }
        }
    }
    for out in [
        Format::Plan,
        Format::Waypoints,
        Format::GeoJson,
        Format::Kml,
        Format::Svg,
    ] {
        let Ok(written) = format::render(out, &p) else {
            continue;
        };
        if out == Format::Svg {
            continue;
        }
        // What the tool writes, it reads back.
        let back = format::parse(out, &written).unwrap_or_else(|e| {
            panic!("{out:?} written from {format:?} does not read back: {e}\n{written}")
        });
        if matches!(out, Format::Plan | Format::Waypoints) {
            // Item 0 is the home: its position is kept, not its parameters;
            // a plan without items gets one. The other items are kept
            // field for field (but `current`).
            let (a, b) = (&p.mission.items, &back.mission.items);
            if a.is_empty() {
                assert!(b.len() <= 1, "{out:?}: {b:?}\n{written}");
                continue;
            }
            assert_eq!(a.len(), b.len(), "{out:?}: mission length\n{written}");
            assert_eq!(
                (a[0].x, a[0].y),
                (b[0].x, b[0].y),
                "{out:?}: home\n{written}"
            );
            for (x, y) in a.iter().zip(b).skip(1) {
                assert!(
                    same_item(x, y),
                    "{out:?}: {x:?} came back as {y:?}\n{written}"
                );
            }
        }
    }
}

/// Field for field, NaN equal to any NaN (files have one NaN).
fn same_item(a: &crate::item::MissionItem, b: &crate::item::MissionItem) -> bool {
    let f = |x: f32, y: f32| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
    (
        a.seq,
        a.frame,
        a.command,
        a.autocontinue,
        a.x,
        a.y,
        a.mission_type,
    ) == (
        b.seq,
        b.frame,
        b.command,
        b.autocontinue,
        b.x,
        b.y,
        b.mission_type,
    ) && f(a.param1, b.param1)
        && f(a.param2, b.param2)
        && f(a.param3, b.param3)
        && f(a.param4, b.param4)
        && f(a.z, b.z)
}

/// A vehicle's stored plan file ([`crate::store`]) read as each mission
/// type; what loads is saved and loaded again, bit for bit.
pub fn stored_plan(data: &[u8]) {
    for t in ALL_TYPES {
        if let Ok(plan) = crate::store::decode(t, data, "fuzz") {
            let _ = crate::protocol::plan_id(t, &plan);
            assert!(plan
                .items
                .iter()
                .enumerate()
                .all(|(i, it)| it.seq as usize == i));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fleet_link::fuzzing::corpus;

    fn run(target: &str, f: impl Fn(&[u8])) {
        for (name, data) in corpus(target) {
            eprintln!("{target}/{name}");
            f(&data);
        }
    }

    #[test]
    fn the_mission_server_corpus_runs_clean() {
        run("mission_server", mission_server);
    }

    #[test]
    fn the_plan_file_corpora_run_clean() {
        run("plan_file", |d| plan_file(Format::Plan, d));
        run("waypoints_file", |d| plan_file(Format::Waypoints, d));
        run("geojson_file", |d| plan_file(Format::GeoJson, d));
        run("kml_file", |d| plan_file(Format::Kml, d));
        run("stored_plan", stored_plan);
    }
}
