//! The zenoh session of a bridge: peer mode, explicit endpoints only (no multicast or gossip
//! scouting, so a bridge meets exactly the peer it is told), the low-latency transport.

use zenoh::Wait as _;

/// Where a bridge's zenoh session listens and what it connects to (zenoh endpoints such as
/// `tcp/10.0.0.1:7447`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Endpoints {
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to (retried until the peer is there).
    pub connect: Vec<String>,
}

/// Why the session could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("zenoh: {what}: {detail}")]
pub struct SessionError {
    /// What was being done.
    pub what: String,
    /// zenoh's error, formatted.
    pub detail: String,
}

fn set(config: &mut zenoh::Config, key: &str, json: &str) -> Result<(), SessionError> {
    config.insert_json5(key, json).map_err(|e| SessionError {
        what: format!("config {key} = {json}"),
        detail: e.to_string(),
    })
}

/// The configuration [`open`] uses: peer mode, the endpoints, scouting off, the low-latency
/// transport (one message per write, no batching; QoS off as it requires), connection retries
/// every 50–500 ms so that a peer started later, or back after a link failure, is found.
pub fn config(endpoints: &Endpoints) -> Result<zenoh::Config, SessionError> {
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut c = zenoh::Config::default();
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "listen/endpoints", &list(&endpoints.listen))?;
    set(&mut c, "connect/endpoints", &list(&endpoints.connect))?;
    set(&mut c, "connect/exit_on_failure", "false")?;
    set(
        &mut c,
        "connect/retry",
        "{period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2}",
    )?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    set(&mut c, "transport/unicast/lowlatency", "true")?;
    set(&mut c, "transport/unicast/qos/enabled", "false")?;
    Ok(c)
}

/// Opens the session (it does not wait for the peer).
pub fn open(endpoints: &Endpoints) -> Result<zenoh::Session, SessionError> {
    if endpoints.listen.is_empty() && endpoints.connect.is_empty() {
        return Err(SessionError {
            what: "endpoints".into(),
            detail: "neither a listen nor a connect endpoint given (scouting is off)".into(),
        });
    }
    zenoh::open(config(endpoints)?)
        .wait()
        .map_err(|e| SessionError {
            what: format!(
                "open (listen {:?}, connect {:?})",
                endpoints.listen, endpoints.connect
            ),
            detail: e.to_string(),
        })
}
