//! The zenoh session of a bridge: peer mode, explicit endpoints only (no multicast or gossip
//! scouting, so a bridge meets exactly the peer it is told), the low-latency transport.

use zenoh::Wait as _;

/// zenoh's environment variable for its runtimes' threads (crate `zenoh-runtime`, RON syntax).
pub const RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// The bridge's [`RUNTIME_ENV`]: the receive and accept runtimes handed over to the network
/// runtime (one worker thread). zenoh 1.10 registers a link's socket with the runtime that
/// opened (`net`) or accepted (`acc`) it but reads it from a task on `rx`: by default every
/// received frame is seen by one runtime's I/O driver thread, which then wakes an `rx` worker,
/// two thread wake-ups per frame. With one runtime, one wake-up. Measured with a zenoh
/// ping-pong between two network namespaces (docs/deployment.md): round trip p50 100 µs → 47 µs.
pub const RUNTIME: &str = "(rx: (handover: net), acc: (handover: net))";

/// Sets [`RUNTIME_ENV`] to [`RUNTIME`] unless the user set it.
///
/// # Safety
/// Changes the process environment: call it before any thread is started (zenoh reads the
/// variable when it starts its first runtime).
pub unsafe fn use_one_io_runtime() {
    if std::env::var_os(RUNTIME_ENV).is_none() {
        // SAFETY: single-threaded, as the caller guarantees.
        unsafe { std::env::set_var(RUNTIME_ENV, RUNTIME) };
    }
}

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
