//! The CANopen wire codec: any frame parses to a message that emits the same frame, or is
//! refused (an id of no profile, a malformed payload), never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_core::canopen::wire::{CanFrame, Message};

fuzz_target!(|input: (u16, &[u8])| {
    let (id, data) = input;
    let Ok(frame) = CanFrame::new(id, data) else {
        assert!(id > 0x7FF || data.len() > 8, "{id:#x} {data:?} refused");
        return;
    };
    if let Ok(m) = Message::parse(&frame) {
        let again = m.emit();
        assert_eq!(
            Message::parse(&again),
            Ok(m),
            "{frame:?} → {m:?} → {again:?}"
        );
    }
});
