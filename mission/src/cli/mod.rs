//! The `mission` tool's subcommands that talk to vehicles. Only
//! [`link`] opens sockets; the protocol itself is the sans-IO
//! [`crate::protocol::MissionClient`].

pub mod convert;
pub mod download;
pub mod info;
pub mod link;
pub mod out;
pub mod report;
pub mod survey;
pub mod upload;

use crate::format::FormatError;
use crate::item::MissionType;
use crate::protocol::TransferError;

/// A plan type named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlanKind {
    Mission,
    Fence,
    Rally,
}

impl PlanKind {
    pub fn mission_type(self) -> MissionType {
        match self {
            Self::Mission => MissionType::Mission,
            Self::Fence => MissionType::Fence,
            Self::Rally => MissionType::Rally,
        }
    }
}

/// Why an upload or download failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(transparent)]
    Link(#[from] link::LinkError),
    #[error("{} transfer failed: {error}", mission_type.name())]
    Transfer {
        mission_type: MissionType,
        error: TransferError,
    },
    #[error("{0}: nothing to transfer")]
    Empty(String),
}
