//! The CiA 402 drive state machine as the master sees it: the state a statusword (0x6041)
//! reports, and the controlword (0x6040) that moves a drive one step towards the state wanted
//! — shutdown → switch on → enable operation, fault reset, quick stop — in cyclic synchronous
//! position mode (0x6060 = 8).

/// The mode of operation the adapter runs its drives in: cyclic synchronous position.
pub const MODE_CSP: i8 = 8;

/// Statusword bit 3: fault.
pub const STATUS_FAULT: u16 = 1 << 3;
/// Statusword bit 7: warning.
pub const STATUS_WARNING: u16 = 1 << 7;
/// Statusword bit 13 in CSP: following error.
pub const STATUS_FOLLOWING_ERROR: u16 = 1 << 13;

/// The states of CiA 402's power drive system (figure 10 of CiA 402-2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// Not ready to switch on (self-test).
    NotReadyToSwitchOn,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    ReadyToSwitchOn,
    /// Switched on.
    SwitchedOn,
    /// Operation enabled: the drive follows its targets.
    OperationEnabled,
    /// Quick stop active: the drive brakes and holds.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
}

impl State {
    /// The state a statusword reports; `None` for a bit pattern CiA 402 does not define.
    pub fn from_status(sw: u16) -> Option<Self> {
        let (m4f, m6f) = (sw & 0x4F, sw & 0x6F);
        Some(match () {
            _ if m4f == 0x00 => State::NotReadyToSwitchOn,
            _ if m4f == 0x40 => State::SwitchOnDisabled,
            _ if m6f == 0x21 => State::ReadyToSwitchOn,
            _ if m6f == 0x23 => State::SwitchedOn,
            _ if m6f == 0x27 => State::OperationEnabled,
            _ if m6f == 0x07 => State::QuickStopActive,
            _ if m4f == 0x0F => State::FaultReactionActive,
            _ if m4f == 0x08 => State::Fault,
            _ => return None,
        })
    }

    /// A statusword that reports this state (the bits CiA 402 defines for it, voltage enabled
    /// where the state has it, nothing else set).
    pub fn status(self) -> u16 {
        match self {
            State::NotReadyToSwitchOn => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::ReadyToSwitchOn => 0x0031,
            State::SwitchedOn => 0x0033,
            State::OperationEnabled => 0x0037,
            State::QuickStopActive => 0x0017,
            State::FaultReactionActive => 0x001F,
            State::Fault => 0x0008,
        }
    }
}

/// Controlword commands (CiA 402-2 table 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// Transitions 2, 6, 8: to ready to switch on.
    Shutdown,
    /// Transition 3: to switched on.
    SwitchOn,
    /// Transition 4 (and 16 from quick stop): to operation enabled.
    EnableOperation,
    /// Transition 5: back to switched on.
    DisableOperation,
    /// Transitions 7, 9, 10, 12: to switch on disabled.
    DisableVoltage,
    /// Transition 11: to quick stop active.
    QuickStop,
    /// Transition 15 (on the rising edge of bit 7): out of fault.
    FaultReset,
}

impl Command {
    /// The controlword (bits 0–3 and 7; the mode-specific bits left clear).
    pub fn controlword(self) -> u16 {
        match self {
            Command::Shutdown => 0x0006,
            Command::SwitchOn => 0x0007,
            Command::EnableOperation => 0x000F,
            Command::DisableOperation => 0x0007,
            Command::DisableVoltage => 0x0000,
            Command::QuickStop => 0x0002,
            Command::FaultReset => 0x0080,
        }
    }
}

/// The command that moves a drive in `state` one step towards operation enabled, or `None`
/// when it is there, or is in a state it leaves by itself (self-test, fault reaction). A
/// fault is reset first; a drive in quick stop is enabled again only when `resume` is set
/// (a quick stop the master asked for stays until it says so).
pub fn towards_enabled(state: State, resume: bool) -> Option<Command> {
    match state {
        State::OperationEnabled | State::NotReadyToSwitchOn | State::FaultReactionActive => None,
        State::Fault => Some(Command::FaultReset),
        State::SwitchOnDisabled => Some(Command::Shutdown),
        State::ReadyToSwitchOn => Some(Command::SwitchOn),
        State::SwitchedOn => Some(Command::EnableOperation),
        State::QuickStopActive => resume.then_some(Command::EnableOperation),
    }
}

/// What a drive does with a controlword in `state` (the drive's side of the machine; the
/// simulated drives and the tests use it). Commands that do not apply leave it where it is.
pub fn next_state(state: State, cw: u16) -> State {
    let bits = cw & 0x8F;
    let is = |c: Command| bits & 0x8F == c.controlword() & 0x8F;
    // Disable voltage (bit 1 clear) wins over everything but fault handling.
    let voltage_off = cw & 0x02 == 0;
    let quick_stop = cw & 0x04 == 0 && !voltage_off;
    match state {
        State::Fault if cw & 0x80 != 0 => State::SwitchOnDisabled,
        State::Fault | State::FaultReactionActive | State::NotReadyToSwitchOn => state,
        _ if voltage_off => State::SwitchOnDisabled,
        State::OperationEnabled | State::QuickStopActive if quick_stop => State::QuickStopActive,
        _ if quick_stop => State::SwitchOnDisabled,
        State::SwitchOnDisabled if is(Command::Shutdown) => State::ReadyToSwitchOn,
        State::ReadyToSwitchOn if is(Command::SwitchOn) => State::SwitchedOn,
        State::ReadyToSwitchOn if is(Command::EnableOperation) => State::SwitchedOn,
        State::SwitchedOn if is(Command::EnableOperation) => State::OperationEnabled,
        State::SwitchedOn | State::OperationEnabled if is(Command::Shutdown) => {
            State::ReadyToSwitchOn
        }
        State::OperationEnabled if is(Command::DisableOperation) => State::SwitchedOn,
        State::QuickStopActive if is(Command::EnableOperation) => State::OperationEnabled,
        _ => state,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [State; 8] = [
        State::NotReadyToSwitchOn,
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::FaultReactionActive,
        State::Fault,
    ];

    #[test]
    fn each_state_reads_back_from_its_statusword_and_extra_bits_do_not_matter() {
        for s in ALL {
            assert_eq!(State::from_status(s.status()), Some(s));
            // Warning, following error, remote, target reached: not part of the state.
            let noisy = s.status() | STATUS_WARNING | STATUS_FOLLOWING_ERROR | 0x0600;
            assert_eq!(State::from_status(noisy), Some(s), "{s:?}");
        }
        // A pattern CiA 402 leaves undefined.
        assert_eq!(State::from_status(0x0001), None);
    }

    #[test]
    fn the_master_brings_every_drive_to_operation_enabled_in_a_few_steps() {
        for start in ALL {
            let mut s = if start == State::FaultReactionActive {
                State::Fault
            } else if start == State::NotReadyToSwitchOn {
                State::SwitchOnDisabled
            } else {
                start
            };
            for _ in 0..5 {
                match towards_enabled(s, true) {
                    Some(c) => s = next_state(s, c.controlword()),
                    None => break,
                }
            }
            assert_eq!(s, State::OperationEnabled, "from {start:?}");
        }
    }

    #[test]
    fn quick_stop_holds_until_the_master_resumes() {
        let s = next_state(State::OperationEnabled, Command::QuickStop.controlword());
        assert_eq!(s, State::QuickStopActive);
        assert_eq!(towards_enabled(s, false), None);
        assert_eq!(
            next_state(s, Command::EnableOperation.controlword()),
            State::OperationEnabled
        );
        // A fault is left only by a fault reset.
        for c in [
            Command::EnableOperation,
            Command::Shutdown,
            Command::SwitchOn,
        ] {
            assert_eq!(next_state(State::Fault, c.controlword()), State::Fault);
        }
        assert_eq!(
            next_state(State::Fault, Command::FaultReset.controlword()),
            State::SwitchOnDisabled
        );
    }
}
