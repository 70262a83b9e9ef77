//! The ROS 2 environment variables that decide which DDS domain and which network the node joins.
//!
//! ros2-client's `Context::new()` always joins domain 0 on every interface; real ROS 2 nodes honour
//! `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY` (Humble) and `ROS_AUTOMATIC_DISCOVERY_RANGE` (Iron and later), so
//! this module reads them and builds the RustDDS participant explicitly. A planner that silently joined
//! domain 0 would drive a different robot's `cmd_vel` in a shared lab.

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::ServiceMapping;
use std::net::{IpAddr, Ipv4Addr};

/// How far discovery may reach.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this host: multicast, locators and discovery announcements restricted to 127.0.0.1.
    Localhost,
    /// Every interface (the ROS default).
    Subnet,
    /// ROS's `OFF` (no discovery beyond the process). RustDDS cannot turn discovery off, so this is run
    /// as [`DiscoveryRange::Localhost`], the closest it offers; the node warns about it.
    Off,
}

/// The highest domain id the standard DDS port mapping allows (ports 7400 + 250·id + … stay below 65536).
pub const MAX_DOMAIN_ID: u16 = 232;

/// A domain id as `ROS_DOMAIN_ID` spells it: an integer 0..=[`MAX_DOMAIN_ID`].
pub fn parse_domain_id(s: &str) -> Option<u16> {
    s.parse::<u16>().ok().filter(|d| *d <= MAX_DOMAIN_ID)
}

/// Resolved DDS settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DdsEnv {
    /// DDS domain (0..=[`MAX_DOMAIN_ID`] for the default port mapping).
    pub domain_id: u16,
    /// Discovery range.
    pub range: DiscoveryRange,
    /// How services and actions map onto DDS topics: rmw_cyclonedds_cpp uses its own request header,
    /// rmw_fastrtps_cpp (the Humble/Jazzy default) the DDS-RPC "enhanced" mapping. Read from
    /// `RMW_IMPLEMENTATION`, which a ROS system sets for all its nodes.
    pub service_mapping: ServiceMapping,
    /// Things the user should know (unparsable values that fell back to a default, OFF approximated).
    pub warnings: Vec<String>,
}

/// Why the environment cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DdsEnvError {
    /// `ROS_DOMAIN_ID` out of range or not a number.
    #[error("ROS_DOMAIN_ID={0:?} is not a valid domain id; use an integer 0..=232 (or unset it for 0)")]
    BadDomain(String),
    /// The DDS participant could not be created.
    #[error(
        "cannot create the DDS participant in domain {domain}: {reason}; check that no firewall or \
             network namespace blocks UDP on the chosen interfaces"
    )]
    Participant {
        /// Domain.
        domain: u16,
        /// RustDDS's error.
        reason: String,
    },
}

impl DdsEnv {
    /// Read `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY` and `ROS_AUTOMATIC_DISCOVERY_RANGE` from the process
    /// environment.
    pub fn from_env() -> Result<DdsEnv, DdsEnvError> {
        let get = |k: &str| std::env::var(k).ok();
        let mut e =
            Self::from_vars(get("ROS_DOMAIN_ID"), get("ROS_LOCALHOST_ONLY"), get("ROS_AUTOMATIC_DISCOVERY_RANGE"))?;
        e.service_mapping = service_mapping_for(get("RMW_IMPLEMENTATION").as_deref(), &mut e.warnings);
        Ok(e)
    }

    /// [`DdsEnv::from_env`] on explicit values (testable without touching the environment).
    pub fn from_vars(
        domain: Option<String>,
        localhost_only: Option<String>,
        range: Option<String>,
    ) -> Result<DdsEnv, DdsEnvError> {
        let mut warnings = Vec::new();
        let domain_id = match domain.as_deref().map(str::trim) {
            None | Some("") => 0,
            Some(s) => parse_domain_id(s).ok_or_else(|| DdsEnvError::BadDomain(s.to_string()))?,
        };
        // Iron+: ROS_AUTOMATIC_DISCOVERY_RANGE wins; ROS_LOCALHOST_ONLY=1 is the Humble spelling of LOCALHOST.
        let range = match range.as_deref().map(|s| s.trim().to_ascii_uppercase()) {
            Some(r) if r == "LOCALHOST" => DiscoveryRange::Localhost,
            Some(r) if r == "SUBNET" || r == "SYSTEM_DEFAULT" => DiscoveryRange::Subnet,
            Some(r) if r == "OFF" => {
                warnings.push(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: RustDDS cannot disable discovery; restricting it to \
                     localhost instead"
                        .to_string(),
                );
                DiscoveryRange::Off
            }
            Some(r) if !r.is_empty() => {
                warnings.push(format!(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE={r:?} is not LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT; \
                     using SUBNET"
                ));
                localhost_from(localhost_only.as_deref())
            }
            _ => localhost_from(localhost_only.as_deref()),
        };
        Ok(DdsEnv { domain_id, range, service_mapping: ServiceMapping::Enhanced, warnings })
    }

    /// Whether traffic is restricted to the loopback interface.
    pub fn localhost_only(&self) -> bool {
        matches!(self.range, DiscoveryRange::Localhost | DiscoveryRange::Off)
    }

    /// Build the ros2-client context on a participant configured from these settings.
    pub fn context(&self) -> Result<ros2_client::Context, DdsEnvError> {
        let mut b = DomainParticipantBuilder::new(self.domain_id);
        if self.localhost_only() {
            // Only 127.0.0.1 is used for multicast joins/sends and advertised as a locator, so peers on
            // other hosts neither discover nor reach this participant.
            b = b.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]).same_host_loopback(true);
        }
        // The participant's threads start inside `build()` and inherit this thread's signal mask.
        let dp = {
            let _blocked = AsyncSignalsBlocked::new();
            b.build()
        }
        .map_err(|e| DdsEnvError::Participant { domain: self.domain_id, reason: e.to_string() })?;
        ros2_client::Context::from_domain_participant(dp)
            .map_err(|e| DdsEnvError::Participant { domain: self.domain_id, reason: format!("{e:?}") })
    }
}

/// Blocks the asynchronous signals on the calling thread while alive; the previous mask returns on drop.
///
/// RustDDS 0.15's event loop ends for good when its `epoll_wait` returns EINTR (it logs "dp_event_loop poll
/// failed: Interrupted system call"). Any signal with a handler that the kernel hands to that thread does
/// this: the node's own Ctrl-C/SIGTERM handler, for one, so the final zero twist could be lost, and entity
/// creation on the dead participant then deadlocks inside RustDDS. Threads inherit their creator's mask, so
/// a participant built under this guard has threads that never take such signals; the kernel delivers them
/// to the threads that did not block them (tokio's, which handles them). Fault signals (SIGSEGV and kin)
/// stay unblocked so a crash in a DDS thread is still reported.
struct AsyncSignalsBlocked {
    #[cfg(unix)]
    old: Option<nix::sys::signal::SigSet>,
}

impl AsyncSignalsBlocked {
    fn new() -> Self {
        #[cfg(unix)]
        {
            use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow, Signal};
            let mut set = SigSet::all();
            for s in [
                Signal::SIGSEGV,
                Signal::SIGBUS,
                Signal::SIGFPE,
                Signal::SIGILL,
                Signal::SIGTRAP,
                Signal::SIGABRT,
                Signal::SIGSYS,
            ] {
                set.remove(s);
            }
            let mut old = SigSet::empty();
            let ok = pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), Some(&mut old)).is_ok();
            Self { old: ok.then_some(old) }
        }
        #[cfg(not(unix))]
        Self {}
    }
}

impl Drop for AsyncSignalsBlocked {
    fn drop(&mut self) {
        #[cfg(unix)]
        if let Some(old) = self.old.take() {
            let _ = nix::sys::signal::pthread_sigmask(nix::sys::signal::SigmaskHow::SIG_SETMASK, Some(&old), None);
        }
    }
}

/// The service mapping of the RMW named by `RMW_IMPLEMENTATION` (unset: Fast DDS, the ROS default).
pub fn service_mapping_for(rmw: Option<&str>, warnings: &mut Vec<String>) -> ServiceMapping {
    match rmw.map(str::trim) {
        None | Some("") | Some("rmw_fastrtps_cpp") | Some("rmw_fastrtps_dynamic_cpp") => ServiceMapping::Enhanced,
        Some("rmw_cyclonedds_cpp") => ServiceMapping::Cyclone,
        Some("rmw_connextdds") => ServiceMapping::Enhanced,
        Some(other) => {
            warnings.push(format!(
                "RMW_IMPLEMENTATION={other:?} is not a DDS RMW this node speaks to; using Fast DDS's service mapping"
            ));
            ServiceMapping::Enhanced
        }
    }
}

fn localhost_from(v: Option<&str>) -> DiscoveryRange {
    if v.map(str::trim) == Some("1") {
        DiscoveryRange::Localhost
    } else {
        DiscoveryRange::Subnet
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &str) -> Option<String> {
        Some(v.to_string())
    }

    #[test]
    fn domain_and_range_follow_ros_rules() {
        let e = DdsEnv::from_vars(s("42"), s("1"), None).unwrap();
        assert_eq!((e.domain_id, e.range), (42, DiscoveryRange::Localhost));
        let e = DdsEnv::from_vars(None, None, None).unwrap();
        assert_eq!((e.domain_id, e.range), (0, DiscoveryRange::Subnet));
        // The Iron+ variable wins over the Humble one.
        let e = DdsEnv::from_vars(None, s("1"), s("SUBNET")).unwrap();
        assert_eq!(e.range, DiscoveryRange::Subnet);
        let e = DdsEnv::from_vars(None, None, s("localhost")).unwrap();
        assert!(e.localhost_only());
        let e = DdsEnv::from_vars(None, None, s("OFF")).unwrap();
        assert!(e.localhost_only() && !e.warnings.is_empty());
        assert!(DdsEnv::from_vars(s("300"), None, None).is_err());
        assert!(DdsEnv::from_vars(s("x"), None, None).is_err());
        let mut w = Vec::new();
        assert_eq!(service_mapping_for(Some("rmw_cyclonedds_cpp"), &mut w), ServiceMapping::Cyclone);
        assert_eq!(service_mapping_for(None, &mut w), ServiceMapping::Enhanced);
        assert!(w.is_empty());
        service_mapping_for(Some("rmw_zenoh_cpp"), &mut w);
        assert_eq!(w.len(), 1);
    }
}
