//! `mission upload --to ADDR PLAN`: send the plans of a `.plan` or
//! `.waypoints` file to a vehicle.

use std::path::PathBuf;

use super::link::{Link, Progress};
use super::{CliError, PlanKind};
use crate::format::{read_any, PlanFile};
use crate::item::{cmd, MissionPlan, MissionType};
use crate::protocol::ClientEvent;

/// Upload a plan file to a vehicle.
#[derive(Debug, Clone, clap::Args)]
pub struct UploadArgs {
    /// The vehicle: tcp:HOST:PORT, udp:HOST:PORT (listen) or udpout:HOST:PORT.
    #[arg(long)]
    pub to: String,
    /// A QGroundControl `.plan` or a `QGC WPL 110` `.waypoints` file.
    pub plan: PathBuf,
    /// Upload only these plan types (default: every type the file holds;
    /// naming an empty one clears it on the vehicle).
    #[arg(long, value_delimiter = ',', value_enum)]
    pub only: Vec<PlanKind>,
    /// The vehicle's system id (default: the first vehicle heard).
    #[arg(long)]
    pub sysid: Option<u8>,
    /// Seconds to wait for the vehicle's heartbeat.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
}

/// The plans to send, in the order mission, fence, rally.
pub fn plans_to_upload<'a>(
    file: &'a PlanFile,
    only: &[PlanKind],
) -> Vec<(MissionType, &'a MissionPlan)> {
    [
        (MissionType::Mission, &file.mission),
        (MissionType::Fence, &file.fence),
        (MissionType::Rally, &file.rally),
    ]
    .into_iter()
    .filter(|(t, p)| {
        if only.is_empty() {
            !p.is_empty()
        } else {
            only.iter().any(|k| k.mission_type() == *t)
        }
    })
    .collect()
}

/// Whether a mission has something to sail besides a home item (MAVSDK
/// users who set a speed get only DO_CHANGE_SPEED items: worth a warning).
pub fn has_navigation(plan: &MissionPlan) -> bool {
    let skip = crate::protocol::first_planned_item(plan);
    plan.items[skip..]
        .iter()
        .any(|i| i.command < 100 || i.command == cmd::NAV_RALLY_POINT)
}

pub fn run(args: &UploadArgs) -> Result<(), CliError> {
    let file = read_any(&args.plan)?;
    let plans = plans_to_upload(&file, &args.only);
    if plans.is_empty() {
        return Err(CliError::Empty(args.plan.display().to_string()));
    }
    if !file.mission.is_empty() && !has_navigation(&file.mission) {
        eprintln!("warning: the mission has no navigation item: the boat will not move");
    }
    let mut link = Link::open(&args.to)?;
    let vehicle = link.wait_vehicle(args.sysid, args.wait)?;
    for (t, plan) in plans {
        let mut client = link.client(vehicle);
        let mut bar = Progress::new(format!("upload {:<7}", t.name()));
        let now = link.now();
        client
            .upload(now, t, plan)
            .map_err(|error| CliError::Transfer {
                mission_type: t,
                error,
            })?;
        let mut outcome = None;
        link.drive(&mut client, |ev| match ev {
            ClientEvent::Progress { done, total, .. } => bar.update(*done, *total),
            ClientEvent::Uploaded { opaque_id, .. } => outcome = Some(Ok(*opaque_id)),
            ClientEvent::Failed { error, .. } => outcome = Some(Err(error.clone())),
            _ => {}
        })?;
        match outcome {
            Some(Ok(id)) => bar.finish(&format!("accepted (plan id {id:#010x})")),
            Some(Err(error)) => {
                bar.finish("failed");
                return Err(CliError::Transfer {
                    mission_type: t,
                    error,
                });
            }
            None => unreachable!("an operation ends with an outcome"),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;
    use crate::item::MissionItem;

    #[test]
    fn uploads_what_the_file_holds_unless_told() {
        let mut r = MissionItem::waypoint(0, Geo::new(57.0, 9.9, 0.0));
        r.command = cmd::NAV_RALLY_POINT;
        let f = PlanFile {
            mission: PlanFile::with_home(
                Geo::new(57.0, 9.9, 0.0),
                vec![MissionItem::waypoint(0, Geo::new(57.001, 9.9, 0.0))],
            ),
            rally: MissionPlan::new(vec![r]),
            ..PlanFile::default()
        };
        let types: Vec<_> = plans_to_upload(&f, &[]).iter().map(|(t, _)| *t).collect();
        assert_eq!(types, vec![MissionType::Mission, MissionType::Rally]);
        let types: Vec<_> = plans_to_upload(&f, &[PlanKind::Fence])
            .iter()
            .map(|(t, _)| *t)
            .collect();
        assert_eq!(
            types,
            vec![MissionType::Fence],
            "an explicit empty type clears"
        );
        assert!(plans_to_upload(&PlanFile::default(), &[]).is_empty());
    }

    #[test]
    fn a_mission_of_speed_changes_only_has_no_navigation() {
        let home = Geo::new(57.0, 9.9, 0.0);
        let speed = MissionItem::command(1, cmd::DO_CHANGE_SPEED, [1.0, 2.0, -1.0, 0.0]);
        assert!(!has_navigation(&PlanFile::with_home(home, vec![speed])));
        let wp = MissionItem::waypoint(2, Geo::new(57.001, 9.9, 0.0));
        assert!(has_navigation(&PlanFile::with_home(home, vec![speed, wp])));
    }
}
