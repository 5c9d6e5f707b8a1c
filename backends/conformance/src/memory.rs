//! Memories: stores keep exact accounts, refuse what exceeds their capacity and what they
//! do not keep, and say which memory refused.

use crate::payload::{as_bytes, bytes, checksum, held_by};
use crate::{Check, Suite};
use kairos_runtime::backend::{MemoryStore, Role};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::units::Bytes;
use std::sync::Arc;

pub(crate) fn checks(s: &Suite) -> Vec<Check> {
    let mut out = Vec::new();
    for m in s.dcg.mem_ids() {
        let mem = s.dcg.memory(m);
        if !s.live(Role::Memory, &mem.kind) {
            continue;
        }
        let check = |what: &str, result: Result<(), String>| Check { what: format!("memory {}: {what}", mem.name), result };
        let mut opener = s.opener();
        let mut store = match opener.memory(m) {
            Ok(st) => st,
            Err(e) => {
                out.push(check("opens", Err(e.to_string())));
                continue;
            }
        };
        // Blocks as it holds them: a device's memory takes what its channels bring in.
        let device = !mem.props.host_visible && !mem.props.file_backed;
        let sample = if device {
            match crate::transfer::carry_in(s, &mut opener, m, bytes(4096, 9)) {
                Ok(p) => Some(p),
                Err(e) => {
                    out.push(check("takes a block its channels bring", Err(e)));
                    continue;
                }
            }
        } else {
            None
        };
        let make = |len: usize, seed: u64| -> Result<Payload, String> {
            match &sample {
                Some(p) => Ok(p.clone()),
                None => held_by(mem, &bytes(len, seed), &s.scratch),
            }
        };
        out.push(check("put, get, replace and remove keep exact bytes", accounts(mem, &make, store.as_mut())));
        out.push(check("refuses more than its capacity, naming itself, and keeps what it had", capacity(mem, &make, store.as_mut())));
        if mem.props.file_backed {
            out.push(check("refuses loaded bytes (it holds file extents)", refuses_bytes(mem, store.as_mut())));
        }
    }
    out
}

/// Makes a block of `len` bytes (a device's memory: the block its channel brought) from a
/// seed.
type Make<'a> = dyn Fn(usize, u64) -> Result<Payload, String> + 'a;

fn expect_bytes(store: &dyn MemoryStore, want: u64) -> Result<(), String> {
    match store.bytes() {
        Bytes(b) if b == want => Ok(()),
        b => Err(format!("bytes() is {b}, should be {}", Bytes(want))),
    }
}

fn accounts(mem: &MemoryDevice, block: &Make<'_>, store: &mut dyn MemoryStore) -> Result<(), String> {
    let small = (mem.capacity.0 / 8).clamp(1, 1 << 16) as usize;
    let base = store.bytes().0;
    let (a, b) = (DataId(1_000_001), DataId(1_000_002));
    let pa = block(small, 1)?;
    store.put(a, pa.clone(), Bytes(small as u64)).map_err(|e| format!("put: {e}"))?;
    store.put(b, block(small / 2 + 1, 2)?, Bytes((small / 2 + 1) as u64)).map_err(|e| format!("put: {e}"))?;
    expect_bytes(store, base + small as u64 + (small / 2 + 1) as u64)?;
    let got = store.get(a).ok_or("get of a block just put found nothing")?;
    if !Arc::ptr_eq(&got, &pa) && mem.props.host_visible {
        let same = as_bytes(&got).map(checksum) == as_bytes(&pa).map(checksum);
        if !same {
            return Err("get returned other bytes than were put".into());
        }
    }
    // Putting a block again replaces it.
    store.put(a, block(small / 4 + 1, 3)?, Bytes((small / 4 + 1) as u64)).map_err(|e| format!("put again: {e}"))?;
    expect_bytes(store, base + (small / 4 + 1) as u64 + (small / 2 + 1) as u64).map_err(|e| format!("after a block was put again: {e}"))?;
    store.remove(a).ok_or("remove of a held block returned nothing")?;
    if store.get(a).is_some() {
        return Err("a removed block is still there".into());
    }
    if store.remove(a).is_some() {
        return Err("a block was removed twice".into());
    }
    store.remove(b).ok_or("remove of a held block returned nothing")?;
    expect_bytes(store, base).map_err(|e| format!("after every block was removed: {e}"))
}

fn capacity(mem: &MemoryDevice, block: &Make<'_>, store: &mut dyn MemoryStore) -> Result<(), String> {
    let keep = DataId(1_000_010);
    store.put(keep, block(16, 4)?, Bytes(16)).map_err(|e| format!("put: {e}"))?;
    let before = store.bytes();
    // A stand-in of the declared size: the store is asked to account for it, not to copy it.
    let over = Bytes(mem.capacity.0 - before.0 + 1);
    let e = match store.put(DataId(1_000_011), block(16, 5)?, over) {
        Ok(()) => return Err(format!("took {over} with {before} held in a memory of {}", mem.capacity)),
        Err(e) => e.to_string(),
    };
    if !e.contains(&mem.name) {
        return Err(format!("the refusal does not name the memory: {e}"));
    }
    if store.bytes() != before || store.get(DataId(1_000_011)).is_some() {
        return Err("a refused put changed what the store holds".into());
    }
    // Replacing the kept block by one too large is refused too, and keeps the old one.
    if store.put(keep, block(16, 6)?, Bytes(mem.capacity.0 + 1)).is_ok() {
        return Err(format!("a block replaced by one of {} was taken", Bytes(mem.capacity.0 + 1)));
    }
    if store.get(keep).is_none() || store.bytes() != before {
        return Err("a refused replacement lost the block it was to replace".into());
    }
    store.remove(keep);
    Ok(())
}

fn refuses_bytes(mem: &MemoryDevice, store: &mut dyn MemoryStore) -> Result<(), String> {
    match store.put(DataId(1_000_020), Arc::new(vec![1u8; 8]), Bytes(8)) {
        Ok(()) => Err("took a block of loaded bytes".into()),
        Err(e) if e.to_string().contains(&mem.name) => Ok(()),
        Err(e) => Err(format!("the refusal does not name the memory: {e}")),
    }
}
