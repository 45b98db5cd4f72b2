//! `mission download --from ADDR OUT`: fetch a vehicle's plans into a
//! `.plan` or `.waypoints` file.

use std::path::PathBuf;

use super::link::{Link, Progress};
use super::{CliError, PlanKind};
use crate::format::{write_any, Format, PlanFile};
use crate::item::MissionType;
use crate::protocol::ClientEvent;

/// Download a vehicle's plans into a file.
#[derive(Debug, Clone, clap::Args)]
pub struct DownloadArgs {
    /// The vehicle: tcp:HOST:PORT, udp:HOST:PORT (listen) or udpout:HOST:PORT.
    #[arg(long)]
    pub from: String,
    /// The file to write (`.plan` holds all three types, `.waypoints` the
    /// mission only). Written only once every download succeeded.
    pub out: PathBuf,
    /// Download only these plan types (default: every type the file can hold).
    #[arg(long, value_delimiter = ',', value_enum)]
    pub only: Vec<PlanKind>,
    /// The vehicle's system id (default: the first vehicle heard).
    #[arg(long)]
    pub sysid: Option<u8>,
    /// Seconds to wait for the vehicle's heartbeat.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
}

/// The types to fetch for an output format.
pub fn types_to_download(format: Format, only: &[PlanKind]) -> Vec<MissionType> {
    let holds = |t: MissionType| format != Format::Waypoints || t == MissionType::Mission;
    crate::protocol::wire::ALL_TYPES
        .into_iter()
        .filter(|t| holds(*t))
        .filter(|t| only.is_empty() || only.iter().any(|k| k.mission_type() == *t))
        .collect()
}

pub fn run(args: &DownloadArgs) -> Result<(), CliError> {
    // Refuse an unknown extension before touching the network.
    let format = Format::from_path(&args.out)?;
    let types = types_to_download(format, &args.only);
    if types.is_empty() {
        return Err(CliError::Empty(args.out.display().to_string()));
    }
    let mut link = Link::open(&args.from)?;
    let vehicle = link.wait_vehicle(args.sysid, args.wait)?;
    let mut file = PlanFile::default();
    for t in types {
        let mut client = link.client(vehicle);
        let mut bar = Progress::new(format!("download {:<7}", t.name()));
        let now = link.now();
        client
            .download(now, t)
            .map_err(|error| CliError::Transfer {
                mission_type: t,
                error,
            })?;
        let mut outcome = None;
        link.drive(&mut client, |ev| match ev {
            ClientEvent::Progress { done, total, .. } => bar.update(*done, *total),
            ClientEvent::Downloaded {
                plan, opaque_id, ..
            } => outcome = Some(Ok((plan.clone(), *opaque_id))),
            ClientEvent::Failed { error, .. } => outcome = Some(Err(error.clone())),
            _ => {}
        })?;
        match outcome {
            Some(Ok((plan, id))) => {
                bar.finish(&format!("{} items (plan id {id:#010x})", plan.len()));
                match t {
                    MissionType::Mission => file.mission = plan,
                    MissionType::Fence => file.fence = plan,
                    MissionType::Rally => file.rally = plan,
                }
            }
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
    write_any(&args.out, &file)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waypoints_files_hold_the_mission_only() {
        assert_eq!(
            types_to_download(Format::Waypoints, &[]),
            vec![MissionType::Mission]
        );
        assert_eq!(types_to_download(Format::Plan, &[]).len(), 3);
        assert_eq!(
            types_to_download(Format::Plan, &[PlanKind::Rally]),
            vec![MissionType::Rally]
        );
        assert!(types_to_download(Format::Waypoints, &[PlanKind::Fence]).is_empty());
    }
}
