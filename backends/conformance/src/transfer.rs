//! Channels: a block of distinct bytes crosses each channel whole, the destination takes it,
//! and a block carried into a device's memory comes back unchanged.

use crate::payload::{as_bytes, bytes, checksum, held_by};
use crate::{Check, PATIENCE, Suite};
use kairos_runtime::backend::{Event, MemoryStore, Role, TransferWork};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::{ChanId, MemId};
use kairos_runtime::exec::open::Opener;
use kairos_runtime::units::Bytes;
use std::sync::Arc;

pub(crate) fn checks(s: &Suite) -> Vec<Check> {
    let mut out = Vec::new();
    for c in s.dcg.chan_ids() {
        let ch = s.dcg.channel(c);
        let (from, to) = (s.dcg.memory(ch.from), s.dcg.memory(ch.to));
        if !(s.live(Role::Channel, &ch.kind) && s.live(Role::Memory, &from.kind) && s.live(Role::Memory, &to.kind)) {
            continue;
        }
        let what = format!("channel {}: a block arrives whole", ch.name);
        if !from.props.host_visible && !from.props.file_backed {
            out.push(Check {
                what: format!("channel {}: carries blocks home (checked by the round trips into {})", ch.name, from.name),
                result: Ok(()),
            });
            continue;
        }
        out.push(Check { what, result: carry(s, c) });
    }
    out
}

/// Sends one block over `c`: `Ok(payload as it arrived)`.
fn send(
    opener: &mut Opener<'_>,
    c: ChanId,
    from: &dyn MemoryStore,
    to: &dyn MemoryStore,
    d: DataId,
    size: Bytes,
    payload: Payload,
) -> Result<Payload, String> {
    let (tx, rx) = crossbeam::channel::unbounded();
    let mut unit = opener.channel(c, from, to, tx).map_err(|e| format!("opening it: {e}"))?;
    unit.submit(TransferWork { transfer: 7, data: d, size, payload });
    match rx.recv_timeout(PATIENCE) {
        Ok(Event::Transfer { transfer: 7, payload: Ok(p), .. }) => Ok(p),
        Ok(Event::Transfer { payload: Err(e), .. }) => Err(format!("the transfer failed: {e}")),
        Ok(Event::Transfer { transfer, .. }) => Err(format!("reported transfer {transfer}, not the one submitted (7)")),
        Ok(Event::Exec { .. }) => Err("a channel reported an E-job".into()),
        Err(e) => Err(format!("no transfer event within {PATIENCE:?}: {e}")),
    }
}

fn carry(s: &Suite, c: ChanId) -> Result<(), String> {
    let ch = s.dcg.channel(c);
    let (from_mem, to_mem) = (s.dcg.memory(ch.from), s.dcg.memory(ch.to));
    let mut opener = s.opener();
    let mut from = opener.memory(ch.from).map_err(|e| e.to_string())?;
    let mut to = opener.memory(ch.to).map_err(|e| e.to_string())?;
    let len = (from_mem.capacity.0.min(to_mem.capacity.0) / 4).clamp(1, 3 << 20) as usize;
    let data = bytes(len, c.0 as u64 + 11);
    let want = checksum(&data);
    let d = DataId(2_000_000 + c.0);
    let size = Bytes(len as u64);
    from.put(d, held_by(from_mem, &data, &s.scratch)?, size).map_err(|e| format!("{} refused the block to send: {e}", from_mem.name))?;
    let sent = from.get(d).ok_or("the source lost the block")?;
    let arrived = send(&mut opener, c, from.as_ref(), to.as_ref(), d, size, sent)?;
    to.put(d, arrived.clone(), size).map_err(|e| format!("{} refused what arrived: {e}", to_mem.name))?;
    if to_mem.props.host_visible {
        let got = as_bytes(&arrived)?;
        return if checksum(got) == want { Ok(()) } else { Err(format!("{} bytes arrived for {len}, or other bytes", got.len())) };
    }
    if to_mem.props.file_backed {
        return Ok(());
    }
    // A device's memory: carry it home over a channel back to host memory.
    let back = s.dcg.out_channels(ch.to).find(|&b| {
        let bm = s.dcg.memory(s.dcg.channel(b).to);
        bm.props.host_visible && s.live(Role::Channel, &s.dcg.channel(b).kind) && s.live(Role::Memory, &bm.kind)
    });
    let Some(b) = back else {
        return Err(format!("no channel leaves {} for a host memory, so what arrived cannot be checked", to_mem.name));
    };
    let home_id = s.dcg.channel(b).to;
    let home = if home_id == ch.from { from } else { opener.memory(home_id).map_err(|e| e.to_string())? };
    let held = to.get(d).ok_or("the device memory lost the block it took")?;
    let returned =
        send(&mut opener, b, to.as_ref(), home.as_ref(), d, size, held).map_err(|e| format!("carried back over {}: {e}", s.dcg.channel(b).name))?;
    let got = as_bytes(&returned).map_err(|e| format!("carried back over {}: {e}", s.dcg.channel(b).name))?;
    if checksum(got) != want {
        return Err(format!("carried back over {}, {} bytes of {len} arrived, or other bytes", s.dcg.channel(b).name, got.len()));
    }
    Ok(())
}

/// `data` carried into device memory `m` over a channel from a host memory, by `opener`: the
/// block as `m` holds it.
pub(crate) fn carry_in(s: &Suite, opener: &mut Opener<'_>, m: MemId, data: Vec<u8>) -> Result<Payload, String> {
    let mem = s.dcg.memory(m);
    let c = s
        .dcg
        .chan_ids()
        .find(|&c| {
            let ch = s.dcg.channel(c);
            let from = s.dcg.memory(ch.from);
            ch.to == m && from.props.host_visible && s.live(Role::Channel, &ch.kind) && s.live(Role::Memory, &from.kind)
        })
        .ok_or_else(|| format!("no channel from a host memory into {}, so no block can reach it", mem.name))?;
    let ch = s.dcg.channel(c);
    let from = opener.memory(ch.from).map_err(|e| e.to_string())?;
    let to = opener.memory(m).map_err(|e| e.to_string())?;
    let size = Bytes(data.len() as u64);
    send(opener, c, from.as_ref(), to.as_ref(), DataId(0), size, Arc::new(data)).map_err(|e| format!("carrying a block in over {}: {e}", ch.name))
}
