//! The shipped EDS (`adapter/robots/gpmp_cia402_drive.eds`) describes what the adapter's
//! codec and master actually do: the objects it writes over SDO (and reads back) exist, are
//! readable and writable and have the size it writes; the PDO mappings and COB-IDs are the
//! frames it sends and reads.

use std::collections::HashMap;

use gpmp_adapter::formats::config::Setup;
use gpmp_core::canopen::master::setup_writes;
use gpmp_core::canopen::wire::{Message, NodeId};

type Sections = HashMap<String, HashMap<String, String>>;

fn eds() -> Sections {
    let text = include_str!("../robots/gpmp_cia402_drive.eds");
    let mut out: Sections = HashMap::new();
    let mut cur = String::new();
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            cur = name.to_ascii_uppercase();
            out.entry(cur.clone()).or_default();
        } else if let Some((k, v)) = line.split_once('=') {
            out.entry(cur.clone())
                .or_default()
                .insert(k.trim().to_string(), v.trim().to_string());
        }
    }
    out
}

fn entry(e: &Sections, index: u16, sub: Option<u8>) -> &HashMap<String, String> {
    let name = match sub {
        Some(s) => format!("{index:04X}SUB{s}"),
        None => format!("{index:04X}"),
    };
    e.get(&name)
        .unwrap_or_else(|| panic!("the EDS has no [{name}]"))
}

fn number(s: &str) -> u32 {
    let s = s.trim();
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16).unwrap(),
        None => s.parse().unwrap(),
    }
}

/// Bytes of a CiA 301 basic data type.
fn size_of_type(t: u32) -> u8 {
    match t {
        0x0002 | 0x0005 => 1,
        0x0003 | 0x0006 => 2,
        0x0004 | 0x0007 => 4,
        _ => panic!("data type 0x{t:04X} not expected here"),
    }
}

#[test]
fn every_listed_object_is_described() {
    let e = eds();
    for list in ["MANDATORYOBJECTS", "OPTIONALOBJECTS"] {
        let l = &e[list];
        let n = number(&l["SupportedObjects"]);
        for i in 1..=n {
            let idx = number(&l[&i.to_string()]) as u16;
            let o = entry(&e, idx, None);
            assert!(o.contains_key("ParameterName"), "0x{idx:04X}");
            if let Some(subs) = o.get("SubNumber") {
                for s in 0..number(subs) as u8 {
                    entry(&e, idx, Some(s));
                }
            }
        }
    }
}

#[test]
fn the_setup_the_master_writes_fits_the_described_objects() {
    let e = eds();
    let setup = Setup::read(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/robot.toml"
    )))
    .unwrap();
    let writes: Vec<_> = setup
        .drives
        .iter()
        .flat_map(|d| setup_writes(&setup.master, d))
        .collect();
    assert!(writes.len() >= 13 * setup.drives.len());
    for (index, sub, value, size) in writes {
        let o = if entry(&e, index, None).get("SubNumber").is_some() {
            entry(&e, index, Some(sub))
        } else {
            assert_eq!(sub, 0);
            entry(&e, index, None)
        };
        assert_eq!(
            size_of_type(number(&o["DataType"])),
            size,
            "0x{index:04X}:{sub}"
        );
        assert_eq!(
            o["AccessType"], "rw",
            "0x{index:04X}:{sub} is not readable and writable"
        );
        if index == 0x6060 {
            assert_eq!(value, 8, "cyclic synchronous position");
            assert_eq!(number(&o["DefaultValue"]), 8);
        }
    }
}

#[test]
fn the_pdo_mappings_are_the_frames_the_adapter_sends_and_reads() {
    let e = eds();
    let node = NodeId::new(5).unwrap();
    let check = |comm: u16, map: u16, objects: [(u16, u32); 2], frame: Message| {
        let f = frame.emit();
        let cob = &entry(&e, comm, Some(1))["DefaultValue"];
        let base = number(cob.trim_start_matches("$NODEID+")) as u16;
        assert_eq!(f.id(), base + node.get() as u16);
        assert_eq!(
            number(&entry(&e, comm, Some(2))["DefaultValue"]),
            1,
            "on SYNC"
        );
        assert_eq!(number(&entry(&e, map, Some(0))["DefaultValue"]), 2);
        let mut bits = 0;
        for (s, (index, len)) in objects.iter().enumerate() {
            let m = number(&entry(&e, map, Some(s as u8 + 1))["DefaultValue"]);
            assert_eq!(m, ((*index as u32) << 16) | len, "0x{map:04X}:{}", s + 1);
            let o = entry(&e, *index, None);
            assert_eq!(size_of_type(number(&o["DataType"])) as u32 * 8, *len);
            assert_eq!(o["PDOMapping"], "1");
            bits += len;
        }
        assert_eq!(bits as usize, 8 * f.data().len());
    };
    check(
        0x1400,
        0x1600,
        [(0x6040, 16), (0x607A, 32)],
        Message::Target {
            node,
            control: 0x000F,
            position: 123,
        },
    );
    check(
        0x1800,
        0x1A00,
        [(0x6041, 16), (0x6064, 32)],
        Message::Actual {
            node,
            status: 0x0237,
            position: -5,
        },
    );
    // The EMCY COB-ID too.
    let emcy = Message::Emcy {
        node,
        code: 0x8612,
        register: 1,
        vendor: [0; 5],
    }
    .emit();
    let cob = &entry(&e, 0x1014, None)["DefaultValue"];
    assert_eq!(
        emcy.id(),
        number(cob.trim_start_matches("$NODEID+")) as u16 + 5
    );
}
