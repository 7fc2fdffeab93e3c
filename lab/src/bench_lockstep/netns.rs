//! Two network namespaces joined by a veth pair, for the rows of `pida bench lockstep` that put
//! the estimator on "another host".

use std::process::Command;

use flight::{Result, bail};

/// A network namespace joined to this one by a veth pair (ours 10.78.0.1, theirs 10.78.0.2),
/// removed on drop.
pub(super) struct Netns {
    pub(super) name: String,
}

impl Netns {
    pub(super) const OURS: &'static str = "10.78.0.1";
    pub(super) const THEIRS: &'static str = "10.78.0.2";

    /// None (said why) when this process may not create namespaces: not root, or no iproute2.
    pub(super) fn up(name: &str) -> Result<Option<Self>> {
        let root = Command::new("id")
            .arg("-u")
            .output()
            .map(|o| o.stdout.starts_with(b"0"))
            .unwrap_or(false);
        if !root || Command::new("ip").arg("-V").output().is_err() {
            println!("the network-namespace rows are not measured: they need root and iproute2");
            return Ok(None);
        }
        let ns = Self {
            name: name.to_owned(),
        };
        let (ours, theirs) = (format!("v{name}"), format!("p{name}"));
        let steps: [&[&str]; 8] = [
            &["netns", "add", name],
            &["link", "add", &ours, "type", "veth", "peer", "name", &theirs],
            &["link", "set", &theirs, "netns", name],
            &["addr", "add", &format!("{}/24", Self::OURS), "dev", &ours],
            &["link", "set", &ours, "up"],
            &[
                "-n",
                name,
                "addr",
                "add",
                &format!("{}/24", Self::THEIRS),
                "dev",
                &theirs,
            ],
            &["-n", name, "link", "set", &theirs, "up"],
            &["-n", name, "link", "set", "lo", "up"],
        ];
        for args in steps {
            let o = Command::new("ip").args(args).output()?;
            if !o.status.success() {
                bail!(
                    "ip {}: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&o.stderr).trim()
                );
            }
        }
        Ok(Some(ns))
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["link", "del", &format!("v{}", self.name)])
            .output();
        let _ = Command::new("ip").args(["netns", "del", &self.name]).output();
    }
}
