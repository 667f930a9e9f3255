//! The CAN cycle's thread as a real-time thread where the system allows it: SCHED_FIFO at the
//! configured priority and a 1 µs timer slack (the default 50 µs slack shows up directly as
//! cycle jitter). Without the privilege (CAP_SYS_NICE, or an rtprio limit) the cycle runs at
//! normal priority and the reason is logged.
#![allow(unsafe_code)] // libc calls: sched_setscheduler, prctl.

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
