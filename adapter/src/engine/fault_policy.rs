//! What ends a halt: the operator by default, or — for the fault kinds the config lists under
//! `[faults.auto_resume]` — the adapter itself, a bounded number of times per kind with a
//! wait that grows by a factor each time. Pure bookkeeping: the run asks it on each new halt
//! and does what it says.

use std::collections::HashMap;
use std::time::Duration;

use gpmp_core::canopen::master::{Fault, FaultKind};

use crate::formats::config::AutoResumeSection;

/// What to do about one halt.
#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    /// Resume after `after`: this is resume `attempt` of `of` for its kind.
    Resume {
        /// The wait first.
        after: Duration,
        /// 1 for the first.
        attempt: u32,
        /// The kind's limit.
        of: u32,
    },
    /// Wait for the operator; `why` says why not automatically.
    AskOperator {
        /// For the log and `gpmp ctl status`.
        why: String,
    },
}

/// Automatic resumes used so far, per kind, against the config's limits.
#[derive(Clone, Debug)]
pub struct FaultPolicy {
    rules: AutoResumeSection,
    used: HashMap<FaultKind, u32>,
}

impl FaultPolicy {
    /// Nothing used yet.
    pub fn new(rules: AutoResumeSection) -> Self {
        Self {
            rules,
            used: HashMap::new(),
        }
    }

    /// The decision for a halt by `fault`; a resume it gives counts against its kind's limit.
    ///
    /// ```
    /// use gpmp_adapter::engine::fault_policy::{Decision, FaultPolicy};
    /// use gpmp_adapter::formats::config::{AutoResumeSection, Retry};
    /// use gpmp_core::canopen::master::Fault;
    /// let rules = AutoResumeSection {
    ///     heartbeat_lost: Some(Retry { retries: 1, after_ms: 500, backoff: 2.0 }),
    ///     ..AutoResumeSection::default()
    /// };
    /// let mut p = FaultPolicy::new(rules);
    /// let blip = Fault::HeartbeatLost { node: 3 };
    /// assert!(matches!(p.decide(&blip), Decision::Resume { attempt: 1, of: 1, .. }));
    /// assert!(matches!(p.decide(&blip), Decision::AskOperator { .. }));
    /// let emcy = Fault::Emcy { node: 2, code: 0x2310 };
    /// assert!(matches!(p.decide(&emcy), Decision::AskOperator { .. }));
    /// ```
    pub fn decide(&mut self, fault: &Fault) -> Decision {
        let kind = fault.kind();
        let Some(rule) = self.rules.of(kind) else {
            return Decision::AskOperator {
                why: format!("{} is not resumed automatically", name(kind)),
            };
        };
        let used = self.used.entry(kind).or_insert(0);
        if *used >= rule.retries {
            return Decision::AskOperator {
                why: format!(
                    "{} was resumed automatically {} times already (the limit)",
                    name(kind),
                    rule.retries
                ),
            };
        }
        let after_ms = rule.after_ms as f64 * (rule.backoff as f64).powi(*used as i32);
        *used += 1;
        Decision::Resume {
            after: Duration::from_secs_f64(after_ms.min(3_600_000.0) / 1e3),
            attempt: *used,
            of: rule.retries,
        }
    }

    /// Automatic resumes used per kind, for the status.
    pub fn used(&self) -> Vec<(FaultKind, u32)> {
        let mut v: Vec<_> = self.used.iter().map(|(k, n)| (*k, *n)).collect();
        v.sort_by_key(|(k, _)| name(*k));
        v
    }
}

/// A kind's name, as `[faults.auto_resume]` spells it.
pub fn name(kind: FaultKind) -> &'static str {
    match kind {
        FaultKind::Requested => "an operator's or the adapter's stop",
        FaultKind::Emcy => "emcy",
        FaultKind::HeartbeatLost => "heartbeat_lost",
        FaultKind::FollowingError => "following_error",
        FaultKind::DriveFault => "drive_fault",
        FaultKind::NotEnabled => "not_enabled",
        FaultKind::LeftOperational => "left_operational",
        FaultKind::Setup => "a refused setup",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::config::Retry;

    #[test]
    fn each_kind_resumes_up_to_its_limit_with_a_growing_wait_and_then_asks() {
        let rules = AutoResumeSection {
            heartbeat_lost: Some(Retry {
                retries: 3,
                after_ms: 100,
                backoff: 2.0,
            }),
            left_operational: Some(Retry {
                retries: 1,
                after_ms: 1000,
                backoff: 1.0,
            }),
            ..AutoResumeSection::default()
        };
        let mut p = FaultPolicy::new(rules);
        let blip = Fault::HeartbeatLost { node: 4 };
        let waits: Vec<_> = (0..3)
            .map(|_| match p.decide(&blip) {
                Decision::Resume { after, .. } => after.as_millis(),
                d => panic!("{d:?}"),
            })
            .collect();
        assert_eq!(waits, [100, 200, 400]);
        assert!(matches!(p.decide(&blip), Decision::AskOperator { .. }));
        // Kinds count apart; one not listed, an operator's stop and a refused setup never
        // resume on their own.
        let reboot = Fault::LeftOperational { node: 2 };
        assert!(matches!(
            p.decide(&reboot),
            Decision::Resume {
                attempt: 1,
                of: 1,
                ..
            }
        ));
        for f in [
            Fault::Emcy {
                node: 1,
                code: 0x2310,
            },
            Fault::Requested,
            Fault::Setup {
                node: 1,
                index: 0x6060,
                sub: 0,
                abort: 0x0602_0000,
            },
        ] {
            assert!(matches!(p.decide(&f), Decision::AskOperator { .. }), "{f}");
        }
        assert_eq!(
            p.used(),
            [
                (FaultKind::HeartbeatLost, 3),
                (FaultKind::LeftOperational, 1)
            ]
        );
    }
}
