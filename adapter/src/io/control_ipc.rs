//! The operator's control of a running adapter: an iceoryx2 request–response service
//! ([`SERVICE_NAME`]) on which the run answers `status`, `resume`, `stop` and `home`. The run
//! is the server ([`ControlServer`], polled from its loops: it never waits on the operator);
//! `gpmp ctl` is a client ([`request`]). Both payloads are `#[repr(C)]` and named
//! ([`REQUEST_TYPE_NAME`], [`RESPONSE_TYPE_NAME`]), so a client in another language declares
//! the same structs under the same names.
#![allow(unsafe_code)] // `#[derive(ZeroCopySend)]` expands to an `unsafe impl`.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

/// The service a run answers on (the config may name another).
pub const SERVICE_NAME: &str = "gpmp/control";
/// The iceoryx2 type name of a request.
pub const REQUEST_TYPE_NAME: &str = "gpmp::ControlRequest";
/// The iceoryx2 type name of a response.
pub const RESPONSE_TYPE_NAME: &str = "gpmp::ControlResponse";
/// Bytes of text a response carries at most (UTF-8; longer text is cut at a character).
pub const RESPONSE_TEXT: usize = 1024;

/// What the operator asks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// What the run is doing: its phase, the fault that halted it, counters.
    Status,
    /// Re-enable the halted drives and go on with the task (back home along the path first).
    Resume,
    /// Halt the drives, checkpoint and end the run (a later run resumes from the checkpoint).
    Stop,
    /// Re-enable the halted drives, go back home along the path, then end the run.
    Home,
}

impl Command {
    const ALL: [Command; 4] = [
        Command::Status,
        Command::Resume,
        Command::Stop,
        Command::Home,
    ];

    /// The code on the wire.
    pub fn code(self) -> u32 {
        match self {
            Command::Status => 1,
            Command::Resume => 2,
            Command::Stop => 3,
            Command::Home => 4,
        }
    }

    /// The command of a code; `None` for one no command has.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.code() == code)
    }

    /// Its name, as `gpmp ctl` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Command::Status => "status",
            Command::Resume => "resume",
            Command::Stop => "stop",
            Command::Home => "home",
        }
    }

    /// The command of a name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// A request: [`Command::code`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("gpmp::ControlRequest")]
pub struct ControlRequest {
    /// The command's code.
    pub command: u32,
}

/// How a request ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Done (status given, resumed, stopping).
    Done,
    /// Refused: the text says why (a resume while the cause of the halt remains, a resume
    /// with nothing halted).
    Refused,
    /// A code no command has.
    Unknown,
}

impl Outcome {
    fn code(self) -> u32 {
        match self {
            Outcome::Done => 0,
            Outcome::Refused => 1,
            Outcome::Unknown => 2,
        }
    }

    fn from_code(c: u32) -> Option<Self> {
        [Outcome::Done, Outcome::Refused, Outcome::Unknown]
            .into_iter()
            .find(|o| o.code() == c)
    }
}

/// A response: the outcome and a text for the operator.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("gpmp::ControlResponse")]
pub struct ControlResponse {
    /// 0 done, 1 refused, 2 unknown command.
    pub outcome: u32,
    /// Bytes of `text` used.
    pub len: u32,
    /// UTF-8.
    pub text: [u8; RESPONSE_TEXT],
}

/// A response as read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reply {
    /// How it ended.
    pub outcome: Outcome,
    /// What the run said.
    pub text: String,
}

impl Reply {
    /// Done, with `text`.
    pub fn done(text: impl Into<String>) -> Self {
        Self {
            outcome: Outcome::Done,
            text: text.into(),
        }
    }

    /// Refused, with the reason.
    pub fn refused(text: impl Into<String>) -> Self {
        Self {
            outcome: Outcome::Refused,
            text: text.into(),
        }
    }

    fn to_wire(&self) -> ControlResponse {
        let mut end = self.text.len().min(RESPONSE_TEXT);
        while !self.text.is_char_boundary(end) {
            end -= 1;
        }
        let mut text = [0u8; RESPONSE_TEXT];
        text[..end].copy_from_slice(&self.text.as_bytes()[..end]);
        ControlResponse {
            outcome: self.outcome.code(),
            len: end as u32,
            text,
        }
    }

    fn from_wire(r: &ControlResponse) -> Result<Self, String> {
        let outcome = Outcome::from_code(r.outcome)
            .ok_or_else(|| format!("a response with outcome {} (0 to 2 defined)", r.outcome))?;
        let len = r.len as usize;
        if len > RESPONSE_TEXT {
            return Err(format!(
                "a response of {len} bytes (at most {RESPONSE_TEXT})"
            ));
        }
        let text = std::str::from_utf8(&r.text[..len])
            .map_err(|e| format!("a response that is not UTF-8: {e}"))?
            .to_string();
        Ok(Self { outcome, text })
    }
}

type ControlService = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    ControlRequest,
    (),
    ControlResponse,
    (),
>;

fn node() -> Result<Node<ipc::Service>, String> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))
}

fn service_name(name: &str) -> Result<ServiceName, String> {
    name.try_into()
        .map_err(|e| format!("service name '{name}': {e:?}"))
}

/// The run's end of the service.
pub struct ControlServer {
    _node: Node<ipc::Service>,
    server: iceoryx2::port::server::Server<ipc::Service, ControlRequest, (), ControlResponse, ()>,
}

impl ControlServer {
    /// Serves `service`. The resources of processes that died holding it (an adapter killed
    /// before) are cleaned up first.
    pub fn new(service: &str) -> Result<Self, String> {
        let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
            if let NodeState::Dead(view) = state {
                let _ = view.blocking_remove_stale_resources(Duration::from_millis(200));
            }
            CallbackProgression::Continue
        });
        let node = node()?;
        let svc: ControlService = node
            .service_builder(&service_name(service)?)
            .request_response::<ControlRequest, ControlResponse>()
            .open_or_create()
            .map_err(|e| format!("control service '{service}': {e:?}"))?;
        let server = svc
            .server_builder()
            .create()
            .map_err(|e| format!("control server: {e:?}"))?;
        Ok(Self {
            _node: node,
            server,
        })
    }

    /// Whether a request is waiting (cheap: the run asks before it builds its status).
    pub fn has_requests(&self) -> bool {
        self.server.has_requests().unwrap_or(false)
    }

    /// Answers every request waiting, each with what `answer` gives for its command (a code
    /// no command has is answered [`Outcome::Unknown`] without asking); how many were
    /// answered. A response that cannot be sent (the client gone) is dropped.
    pub fn poll(&self, mut answer: impl FnMut(Command) -> Reply) -> usize {
        let mut n = 0;
        while let Ok(Some(req)) = self.server.receive() {
            n += 1;
            let code = req.payload().command;
            let reply = match Command::from_code(code) {
                Some(c) => answer(c),
                None => Reply {
                    outcome: Outcome::Unknown,
                    text: format!("no command has code {code}"),
                },
            };
            let _ = req.send_copy(reply.to_wire());
        }
        n
    }
}

/// Sends `command` to the run serving `service` and waits up to `timeout` for its answer.
pub fn request(service: &str, command: Command, timeout: Duration) -> Result<Reply, String> {
    let node = node()?;
    let svc: ControlService = node
        .service_builder(&service_name(service)?)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .map_err(|e| format!("no run serves '{service}' ({e:?})"))?;
    let client = svc
        .client_builder()
        .create()
        .map_err(|e| format!("control client: {e:?}"))?;
    let t0 = Instant::now();
    let pending = client
        .send_copy(ControlRequest {
            command: command.code(),
        })
        .map_err(|e| format!("sending '{}': {e:?}", command.name()))?;
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Reply::from_wire(r.payload()),
            Ok(None) => {}
            Err(e) => return Err(format!("receiving the answer: {e:?}")),
        }
        if t0.elapsed() > timeout {
            return Err(format!(
                "no answer to '{}' within {timeout:?} ({} run(s) serving '{service}')",
                command.name(),
                pending.number_of_server_connections()
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_carry_their_names_and_commands_their_codes() {
        assert_eq!(
            unsafe { <ControlRequest as ZeroCopySend>::type_name() },
            REQUEST_TYPE_NAME
        );
        assert_eq!(
            unsafe { <ControlResponse as ZeroCopySend>::type_name() },
            RESPONSE_TYPE_NAME
        );
        for c in Command::ALL {
            assert_eq!(Command::from_code(c.code()), Some(c));
            assert_eq!(Command::parse(c.name()), Some(c));
        }
        assert_eq!(Command::from_code(0), None);
        assert_eq!(Command::parse("reboot"), None);
    }

    #[test]
    fn a_reply_survives_the_wire_and_a_long_text_is_cut_at_a_character() {
        let r = Reply::refused("cannot resume: node 4: heartbeat lost");
        assert_eq!(Reply::from_wire(&r.to_wire()), Ok(r));
        let long = Reply::done("é".repeat(RESPONSE_TEXT));
        let back = Reply::from_wire(&long.to_wire()).unwrap();
        assert!(back.text.len() <= RESPONSE_TEXT && back.text.chars().all(|c| c == 'é'));
        let mut bad = long.to_wire();
        bad.len = RESPONSE_TEXT as u32 + 1;
        assert!(Reply::from_wire(&bad).is_err());
        bad.len = 1;
        assert!(Reply::from_wire(&bad).is_err(), "half a character");
        bad.outcome = 7;
        assert!(Reply::from_wire(&bad).is_err());
    }

    #[test]
    fn a_client_gets_the_servers_answer_and_a_clear_error_without_a_server() {
        let name = format!("gpmp/test/control/{}", std::process::id());
        let err = request(&name, Command::Status, Duration::from_millis(200)).unwrap_err();
        assert!(err.contains("no run serves"), "{err}");
        let server = ControlServer::new(&name).unwrap();
        let client = {
            let name = name.clone();
            std::thread::spawn(move || request(&name, Command::Resume, Duration::from_secs(10)))
        };
        let mut asked = Vec::new();
        let t0 = Instant::now();
        while asked.is_empty() && t0.elapsed() < Duration::from_secs(10) {
            server.poll(|c| {
                asked.push(c);
                Reply::refused("cannot resume: node 2: heartbeat lost")
            });
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(asked, [Command::Resume]);
        let reply = client.join().unwrap().unwrap();
        assert_eq!(reply.outcome, Outcome::Refused);
        assert_eq!(reply.text, "cannot resume: node 2: heartbeat lost");
    }
}
