//! SETUP_SIGNING, the vehicle side: who may set the key, and when.
//!
//! As ArduPilot does it: the key is taken only from a trusted link (the
//! host says which: in `sitl run` the TCP ports) and never while armed; an
//! all-zero key turns signing off. SETUP_SIGNING has no answer of its own
//! in MAVLink, so every outcome is told by STATUSTEXT. Taking the key is the
//! host's job ([`VehicleEvent::SigningKey`]): it stores key and timestamp
//! in the state directory first and turns signing on its links only when
//! they are saved ([`Vehicle::signing_applied`]), so a key that could not
//! be kept is never used.
//!
//! The key itself never leaves the vehicle: it is not logged, not printed
//! (`SecretKey`'s `Debug` hides it) and not forwarded.

use fleet_link::dialect::SETUP_SIGNING_DATA;
use fleet_link::{Origin, SecretKey};

use super::backend::{Severity, VehicleBackend};
use super::{Vehicle, VehicleEvent};

impl<B: VehicleBackend> Vehicle<B> {
    pub(super) fn setup_signing(&mut self, now: f64, from: Origin, s: &SETUP_SIGNING_DATA) {
        if !self.inbound_trusted {
            tracing::warn!(?from, "SETUP_SIGNING refused: not a trusted link");
            self.text(
                Severity::Warning,
                "Signing setup refused: not a trusted link",
            );
            return;
        }
        if self.backend.snapshot(now).armed {
            self.text(Severity::Warning, "Signing setup refused: vehicle armed");
            return;
        }
        self.events.push_back(VehicleEvent::SigningKey {
            key: SecretKey::new(s.secret_key),
            initial_timestamp: s.initial_timestamp,
        });
    }

    /// The host's answer to a [`VehicleEvent::SigningKey`]: `Ok(on)` when
    /// the key was saved and is in force (`on`: signing on, false: the zero
    /// key turned it off), `Err(why)` when it could not be saved and
    /// nothing changed.
    pub fn signing_applied(&mut self, result: Result<bool, String>) {
        match result {
            Ok(true) => self.text(Severity::Notice, "Signing on: unsigned frames refused"),
            Ok(false) => self.text(Severity::Notice, "Signing off"),
            Err(why) => {
                tracing::error!("signing key not saved: {why}");
                self.text(Severity::Error, "Signing key not saved: unchanged");
            }
        }
    }
}
