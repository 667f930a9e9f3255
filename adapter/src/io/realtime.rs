//! The CAN cycle's thread as a real-time thread where the system allows it: SCHED_FIFO at the
//! configured priority and a 1 µs timer slack (the default 50 µs slack shows up directly as
//! cycle jitter). Without the privilege (CAP_SYS_NICE, or an rtprio limit) the cycle runs at
//! normal priority and the reason is logged.
//!
//! A real-time thread must also never wait on a page fault: [`lock_memory`] locks what the
//! process has mapped (its code above all) into RAM, the first step of every PREEMPT_RT
//! application. Without it a code path the cycle takes for the first time (the first foreign
//! frame, the first halt) is read from disk on demand — most likely what stalled the cycle
//! 40–100 ms in the HIL runs reading the VM's 9p root, while the drives went on sending
//! heartbeats (gone with the lock; not confirmed by a fault count taken without it).
#![allow(unsafe_code)] // libc calls: sched_setscheduler, prctl, mlockall, getrusage.

/// Makes the calling thread real-time at `priority` (1–99); `Err` says why it could not.
pub fn make_current_thread_realtime(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("priority {priority} is not 1–99"));
    }
    // SAFETY: prctl with PR_SET_TIMERSLACK takes an integer argument and touches no memory.
    let slack = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param for the duration of the call; pid 0 is this thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(format!(
            "SCHED_FIFO {priority}: {} (run with CAP_SYS_NICE or an rtprio limit)",
            std::io::Error::last_os_error()
        ));
    }
    if slack != 0 {
        return Err(format!("timer slack: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// Locks every page the process has mapped now into RAM (`mlockall(MCL_CURRENT)`), faulting
/// in what is not resident yet. Later allocations are not locked: `MCL_FUTURE` would make
/// any allocation past the locked-memory limit fail, and the cycle allocates nothing. `Err`
/// says why it could not (run with CAP_IPC_LOCK or a memlock limit above the process's size).
pub fn lock_memory() -> Result<(), String> {
    // SAFETY: mlockall takes flags only and touches no memory of ours.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT) };
    if rc != 0 {
        return Err(format!(
            "mlockall: {} (run with CAP_IPC_LOCK or a higher memlock limit)",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// The calling thread's major page faults so far (a fault that had to read from disk):
/// a real-time thread should have none once running. `None` where the system cannot say.
pub fn thread_major_faults() -> Option<u64> {
    // SAFETY: an all-zero rusage is a valid value of the plain C struct.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `u` is a valid, writable rusage for the duration of the call.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut u) };
    (rc == 0).then_some(u.ru_majflt as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_reads_its_major_faults() {
        let before = thread_major_faults().expect("getrusage(RUSAGE_THREAD) on Linux");
        let after = thread_major_faults().unwrap();
        assert!(after >= before);
    }

    #[test]
    fn an_out_of_range_priority_is_refused_before_any_call() {
        assert!(make_current_thread_realtime(0)
            .unwrap_err()
            .contains("1–99"));
        assert!(make_current_thread_realtime(100).is_err());
    }
}
