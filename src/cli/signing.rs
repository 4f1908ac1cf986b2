//! Signing options shared by `sim` and `companion`: where the GCS link's MAVLink 2 signing key
//! comes from and whether SETUP_SIGNING may set one over an unsigned link.

use std::path::PathBuf;

use clap::Args;

use sailmpc::flight_controller::gcs_signing::SigningOptions;
use sailmpc::link::signing::SecretKey;

/// MAVLink 2 signing on the GCS link (off unless a key is given or stored).
#[derive(Debug, Args, Default)]
pub struct SigningArgs {
    /// Sign the GCS link with key SHA-256(TEXT), as MAVProxy's `signing setup TEXT` does
    /// (visible to other local users in the process list: prefer --signing-key-file).
    #[arg(long, value_name = "TEXT", conflicts_with = "signing_key_file")]
    signing_passphrase: Option<String>,
    /// Sign the GCS link with the key in FILE: 32 raw bytes or 64 hex digits.
    #[arg(long, value_name = "FILE")]
    signing_key_file: Option<PathBuf>,
    /// While no key is set, accept SETUP_SIGNING from an unsigned ground station (off: a key can
    /// then only come from these options, the stored key, or a link signed with the key).
    #[arg(long)]
    allow_signing_setup: bool,
}

impl SigningArgs {
    /// The options, with the key read or derived; errors name the file or the problem.
    pub fn options(&self) -> anyhow::Result<SigningOptions> {
        let key = match (&self.signing_passphrase, &self.signing_key_file) {
            (Some(p), _) => Some(SecretKey::from_passphrase(p)?),
            (None, Some(f)) => Some(SecretKey::from_file(f)?),
            (None, None) => None,
        };
        if key.as_ref().is_some_and(SecretKey::is_zero) {
            anyhow::bail!("the signing key is all zeros, which means signing off");
        }
        Ok(SigningOptions {
            key,
            allow_setup: self.allow_signing_setup,
        })
    }
}
