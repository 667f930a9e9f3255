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

/// The quick-stop option code (object 0x605A): how a drive ends a quick stop. 0–4 brake (0:
/// not at all, the drive function disabled) and end in *switch on disabled* (transition 12);
/// 5–8 brake and stay in *quick stop active*, from where *enable operation* (transition 16)
/// takes the drive back. Manufacturer-specific (negative) codes are not this profile's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QuickStopOption(i16);

impl QuickStopOption {
    /// CiA 402's default: brake on the quick-stop ramp (0x6085), then switch on disabled.
    pub const DEFAULT: Self = Self(2);

    /// The option `code`, if CiA 402 defines it (0 to 8).
    ///
    /// ```
    /// use gpmp_core::canopen::cia402::QuickStopOption;
    /// assert!(QuickStopOption::new(6).unwrap().stays_in_quick_stop());
    /// assert!(!QuickStopOption::new(2).unwrap().stays_in_quick_stop());
    /// assert!(QuickStopOption::new(9).is_none() && QuickStopOption::new(-1).is_none());
    /// ```
    pub fn new(code: i16) -> Option<Self> {
        (0..=8).contains(&code).then_some(Self(code))
    }

    /// The code, as written to 0x605A.
    pub fn code(self) -> i16 {
        self.0
    }

    /// Whether the drive stays in quick stop active once stopped (5–8).
    pub fn stays_in_quick_stop(self) -> bool {
        self.0 >= 5
    }

    /// Whether the drive brakes at all (0 disables the drive function at once).
    pub fn brakes(self) -> bool {
        self.0 != 0
    }
}

impl Default for QuickStopOption {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The command a controlword's bits 0–3 give (CiA 402-2 table 4); bit 7 is the fault reset's,
/// which only its rising edge gives.
fn decode(cw: u16) -> Command {
    match cw & 0x0F {
        c if c & 0x02 == 0 => Command::DisableVoltage,
        c if c & 0x04 == 0 => Command::QuickStop,
        c if c & 0x01 == 0 => Command::Shutdown,
        c if c & 0x08 == 0 => Command::SwitchOn,
        _ => Command::EnableOperation,
    }
}

/// A controlword that is no transition from the state the drive is in (enable operation in
/// switch on disabled, say): a drive that follows CiA 402 stays where it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refused {
    /// The state the drive stays in.
    pub state: State,
    /// The controlword it refused.
    pub controlword: u16,
}

impl core::fmt::Display for Refused {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "controlword 0x{:04X} is no transition from {:?}",
            self.controlword, self.state
        )
    }
}

impl core::error::Error for Refused {}

/// The command that moves a drive in `state` one step towards operation enabled, or `None`
/// when it is there, or is in a state it leaves by itself (self-test, fault reaction, a quick
/// stop that ends in switch on disabled under `option`). A fault is reset first; a drive that
/// stays in quick stop under `option` is enabled again (transition 16) only when `resume` is
/// set (a quick stop the master asked for stays until it says so).
pub fn towards_enabled(state: State, resume: bool, option: QuickStopOption) -> Option<Command> {
    match state {
        State::OperationEnabled | State::NotReadyToSwitchOn | State::FaultReactionActive => None,
        State::Fault => Some(Command::FaultReset),
        State::SwitchOnDisabled => Some(Command::Shutdown),
        State::ReadyToSwitchOn => Some(Command::SwitchOn),
        State::SwitchedOn => Some(Command::EnableOperation),
        State::QuickStopActive => {
            (resume && option.stays_in_quick_stop()).then_some(Command::EnableOperation)
        }
    }
}

/// What a drive in `state` does with controlword `cw` when the one before was `previous`
/// (the drive's side of CiA 402-2 figure 10 and table 4; the simulated drives and the tests
/// use it): the state it goes to, the same one for a command that keeps it there, or
/// [`Refused`] for a command that is no transition from `state`. A fault is left only on the
/// rising edge of bit 7 (transition 15); quick stop active is left by enable operation only
/// when `option` stays in it (transition 16). The transitions a drive makes by itself (self-test
/// done, fault reaction done, a quick stop ended under options 0–4) are its own, not a
/// controlword's.
///
/// ```
/// use gpmp_core::canopen::cia402::{next_state, Command, QuickStopOption, State};
/// let cw = |c: Command| c.controlword();
/// let qs = QuickStopOption::DEFAULT;
/// // Enable operation from switch on disabled is no transition: the drive stays.
/// assert!(next_state(State::SwitchOnDisabled, 0, cw(Command::EnableOperation), qs).is_err());
/// // A fault reset held high resets once, on its edge.
/// let reset = cw(Command::FaultReset);
/// assert_eq!(next_state(State::Fault, 0, reset, qs), Ok(State::SwitchOnDisabled));
/// assert_eq!(next_state(State::Fault, reset, reset, qs), Ok(State::Fault));
/// ```
pub fn next_state(
    state: State,
    previous: u16,
    cw: u16,
    option: QuickStopOption,
) -> Result<State, Refused> {
    let refused = Err(Refused {
        state,
        controlword: cw,
    });
    let rising_reset = cw & 0x80 != 0 && previous & 0x80 == 0;
    let command = decode(cw);
    match state {
        State::NotReadyToSwitchOn | State::FaultReactionActive => Ok(state),
        State::Fault if rising_reset => Ok(State::SwitchOnDisabled),
        State::Fault => Ok(state),
        State::SwitchOnDisabled => match command {
            Command::Shutdown => Ok(State::ReadyToSwitchOn),
            Command::DisableVoltage | Command::QuickStop => Ok(state),
            _ => refused,
        },
        State::ReadyToSwitchOn => match command {
            Command::Shutdown => Ok(state),
            Command::SwitchOn => Ok(State::SwitchedOn),
            // Switch on + enable operation: transitions 3 and 4.
            Command::EnableOperation => Ok(State::OperationEnabled),
            _ => Ok(State::SwitchOnDisabled),
        },
        State::SwitchedOn => match command {
            Command::Shutdown => Ok(State::ReadyToSwitchOn),
            Command::SwitchOn => Ok(state),
            Command::EnableOperation => Ok(State::OperationEnabled),
            _ => Ok(State::SwitchOnDisabled),
        },
        State::OperationEnabled => match command {
            Command::Shutdown => Ok(State::ReadyToSwitchOn),
            Command::SwitchOn => Ok(State::SwitchedOn),
            Command::EnableOperation => Ok(state),
            Command::QuickStop => Ok(State::QuickStopActive),
            _ => Ok(State::SwitchOnDisabled),
        },
        State::QuickStopActive => match command {
            Command::QuickStop => Ok(state),
            Command::DisableVoltage => Ok(State::SwitchOnDisabled),
            Command::EnableOperation if option.stays_in_quick_stop() => Ok(State::OperationEnabled),
            _ => refused,
        },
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

    const COMMANDS: [Command; 7] = [
        Command::Shutdown,
        Command::SwitchOn,
        Command::EnableOperation,
        Command::DisableOperation,
        Command::DisableVoltage,
        Command::QuickStop,
        Command::FaultReset,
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

    /// CiA 402-2 figure 10 written out as its numbered transitions: (from, command, to).
    const TRANSITIONS: [(State, Command, State); 13] = [
        (
            State::SwitchOnDisabled,
            Command::Shutdown,
            State::ReadyToSwitchOn,
        ), // 2
        (State::ReadyToSwitchOn, Command::SwitchOn, State::SwitchedOn), // 3
        (
            State::SwitchedOn,
            Command::EnableOperation,
            State::OperationEnabled,
        ), // 4
        (
            State::OperationEnabled,
            Command::DisableOperation,
            State::SwitchedOn,
        ), // 5
        (State::SwitchedOn, Command::Shutdown, State::ReadyToSwitchOn), // 6
        (
            State::ReadyToSwitchOn,
            Command::DisableVoltage,
            State::SwitchOnDisabled,
        ), // 7
        (
            State::ReadyToSwitchOn,
            Command::QuickStop,
            State::SwitchOnDisabled,
        ), // 7
        (
            State::OperationEnabled,
            Command::Shutdown,
            State::ReadyToSwitchOn,
        ), // 8
        (
            State::OperationEnabled,
            Command::DisableVoltage,
            State::SwitchOnDisabled,
        ), // 9
        (
            State::SwitchedOn,
            Command::DisableVoltage,
            State::SwitchOnDisabled,
        ), // 10
        (
            State::SwitchedOn,
            Command::QuickStop,
            State::SwitchOnDisabled,
        ), // 10
        (
            State::OperationEnabled,
            Command::QuickStop,
            State::QuickStopActive,
        ), // 11
        (
            State::QuickStopActive,
            Command::DisableVoltage,
            State::SwitchOnDisabled,
        ), // 12
    ];

    #[test]
    fn the_numbered_transitions_of_the_standard_are_taken_and_nothing_else_moves() {
        let qs = QuickStopOption::DEFAULT;
        for (from, c, to) in TRANSITIONS {
            assert_eq!(
                next_state(from, 0, c.controlword(), qs),
                Ok(to),
                "{from:?} {c:?}"
            );
        }
        // Every other (state, command) either keeps the state or is refused; only 15 and 16
        // and switch on + enable operation (3 + 4) move besides the table above.
        for from in ALL {
            for c in COMMANDS {
                let moved = next_state(from, 0, c.controlword(), qs).is_ok_and(|s| s != from);
                let listed = TRANSITIONS.iter().any(|&(f, k, _)| {
                    f == from && k.controlword() & 0x0F == c.controlword() & 0x0F
                });
                let extra = matches!(
                    (from, c),
                    (State::Fault, Command::FaultReset)
                        | (State::ReadyToSwitchOn, Command::EnableOperation)
                );
                assert_eq!(moved, listed || extra, "{from:?} {c:?}");
            }
        }
    }

    #[test]
    fn illegal_commands_are_refused_and_leave_the_drive_where_it_is() {
        let qs = QuickStopOption::DEFAULT;
        let cw = |c: Command| c.controlword();
        for c in [Command::SwitchOn, Command::EnableOperation] {
            assert_eq!(
                next_state(State::SwitchOnDisabled, 0, cw(c), qs),
                Err(Refused {
                    state: State::SwitchOnDisabled,
                    controlword: cw(c)
                })
            );
        }
        // Transition 16 only under options 5–8.
        assert!(next_state(State::QuickStopActive, 0, cw(Command::EnableOperation), qs).is_err());
        let stays = QuickStopOption::new(6).unwrap();
        assert_eq!(
            next_state(
                State::QuickStopActive,
                0,
                cw(Command::EnableOperation),
                stays
            ),
            Ok(State::OperationEnabled)
        );
        assert!(next_state(State::QuickStopActive, 0, cw(Command::Shutdown), stays).is_err());
    }

    #[test]
    fn a_fault_is_left_on_the_rising_edge_of_bit_7_only() {
        let qs = QuickStopOption::DEFAULT;
        let reset = Command::FaultReset.controlword();
        for c in COMMANDS {
            let to = next_state(State::Fault, 0, c.controlword(), qs);
            let want = if c == Command::FaultReset {
                State::SwitchOnDisabled
            } else {
                State::Fault
            };
            assert_eq!(to, Ok(want), "{c:?}");
        }
        // Held high: no edge, no reset.
        assert_eq!(next_state(State::Fault, reset, reset, qs), Ok(State::Fault));
        assert_eq!(next_state(State::Fault, reset, 0, qs), Ok(State::Fault));
    }

    #[test]
    fn the_master_brings_every_drive_to_operation_enabled_from_where_it_stands() {
        for option in (0..=8).filter_map(QuickStopOption::new) {
            for start in ALL {
                // The states a drive leaves by itself: where it goes from them.
                let mut s = match start {
                    State::FaultReactionActive => State::Fault,
                    State::NotReadyToSwitchOn => State::SwitchOnDisabled,
                    State::QuickStopActive if !option.stays_in_quick_stop() => {
                        State::SwitchOnDisabled
                    }
                    _ => start,
                };
                let mut previous = 0;
                for _ in 0..5 {
                    let Some(c) = towards_enabled(s, true, option) else {
                        break;
                    };
                    let cw = c.controlword();
                    s = next_state(s, previous, cw, option).expect("a legal step");
                    previous = cw;
                }
                assert_eq!(
                    s,
                    State::OperationEnabled,
                    "from {start:?} under {option:?}"
                );
            }
        }
    }

    #[test]
    fn quick_stop_holds_until_the_master_resumes() {
        let stays = QuickStopOption::new(5).unwrap();
        let qs = Command::QuickStop.controlword();
        let s = next_state(State::OperationEnabled, 0, qs, stays).unwrap();
        assert_eq!(s, State::QuickStopActive);
        assert_eq!(towards_enabled(s, false, stays), None);
        assert_eq!(
            towards_enabled(s, true, stays),
            Some(Command::EnableOperation)
        );
        // Under the default the drive ends the quick stop in switch on disabled by itself:
        // nothing to send meanwhile.
        assert_eq!(
            towards_enabled(State::QuickStopActive, true, QuickStopOption::DEFAULT),
            None
        );
    }
}
