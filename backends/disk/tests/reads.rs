//! The disk channel really reads the disk: each read of an extent is fetched from storage,
//! not from the page cache, and arrives as the loader built it.

use kairos_backend_disk::storage_read_bytes;
use kairos_runtime::backend::{Event, TransferWork};
use kairos_runtime::data::Payload;
use kairos_runtime::exec::open::Opener;
use kairos_runtime::exec::store::HeapStore;
use kairos_runtime::ondisk::LoadFn;
use kairos_runtime::{ChanId, ClusterSpec, DataId, Dcg, KernelFormat, MemId, MemoryProps, OnDisk, Registry};
use std::io::{Read, Write};
use std::sync::Arc;

const LEN: usize = 24 << 20;

fn registry() -> Registry {
    let mut r = Registry::new();
    kairos_backend_disk::register(&mut r).unwrap();
    r.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    r.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    r
}

fn spec(r: &Registry) -> Dcg {
    let text = r#"
        [[node]]
        name = "n"
        memory = [ { name = "disk", kind = "disk", capacity = "1 GiB" }, { name = "ram", kind = "host", capacity = "1 GiB" } ]
        compute = [ { name = "c", backend = "cpu", class = "core", memory = "ram" } ]
        channel = [ { from = "disk", to = "ram", kind = "disk", latency = "1 ms", bandwidth = "1 GB/s" } ]
    "#;
    Dcg::from_spec(&ClusterSpec::parse(text, "disk.toml".as_ref(), r).unwrap())
}

fn checksum(bytes: &[u8]) -> u64 {
    bytes.chunks(8).fold(0u64, |h, c| h.rotate_left(5) ^ c.iter().fold(0u64, |a, &b| a << 8 | b as u64))
}

#[test]
fn every_read_hits_the_disk_and_arrives_whole() {
    let Some(_) = storage_read_bytes() else {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "/proc/self/io has no read_bytes: cannot check reads reach the disk");
        eprintln!("skipped: this kernel does not account storage reads in /proc/self/io");
        return;
    };
    let path = std::env::temp_dir().join(format!("kairos-disk-reads-{}", std::process::id()));
    let bytes: Vec<u8> = (0..LEN as u64).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    {
        let mut f = std::fs::File::create(&path).unwrap();
        f.write_all(b"skip").unwrap();
        f.write_all(&bytes).unwrap();
        f.sync_all().unwrap();
    }
    let load: LoadFn = Arc::new(|r: &mut dyn Read| {
        let mut v = Vec::new();
        r.read_to_end(&mut v).map_err(|e| e.to_string())?;
        Ok(Arc::new(v) as Payload)
    });
    let extent: Payload = Arc::new(OnDisk { path: path.clone(), offset: 4, len: LEN as u64, load });
    let r = registry();
    let dcg = spec(&r);
    let none = Default::default();
    let mut opener = Opener::new(&dcg, &r, &none);
    let mut store = opener.memory(MemId(0)).unwrap();
    store.put(DataId(0), extent, kairos_runtime::Bytes(LEN as u64)).unwrap();
    let (tx, rx) = crossbeam::channel::unbounded();
    let mut unit = opener.channel(ChanId(0), store.as_ref(), &HeapStore::default(), tx).unwrap();
    for round in 0..2 {
        let before = storage_read_bytes().unwrap();
        let payload = store.get(DataId(0)).unwrap();
        unit.submit(TransferWork { transfer: round, data: DataId(0), size: kairos_runtime::Bytes(LEN as u64), payload });
        let Event::Transfer { payload, io_bytes, .. } = rx.recv().unwrap() else { panic!("a transfer event") };
        let read = storage_read_bytes().unwrap() - before;
        let got = payload.unwrap();
        let got = got.downcast_ref::<Vec<u8>>().unwrap();
        assert_eq!((got.len(), checksum(got)), (LEN, checksum(&bytes)), "read {round} arrives whole");
        assert_eq!(io_bytes, LEN as u64);
        assert!(read as f64 >= 0.9 * LEN as f64, "read {round} fetched {read} bytes from storage for a {LEN}-byte extent: served by the page cache");
    }
    // The control: without the channel's advice, a second plain read comes from the cache.
    let _ = std::fs::read(&path).unwrap();
    let before = storage_read_bytes().unwrap();
    let _ = std::fs::read(&path).unwrap();
    let cached = storage_read_bytes().unwrap() - before;
    assert!((cached as f64) < 0.1 * LEN as f64, "a cached read fetched {cached} bytes: the accounting cannot tell");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_disk_memory_refuses_bytes_in_memory() {
    let r = registry();
    let dcg = spec(&r);
    let none = Default::default();
    let mut store = Opener::new(&dcg, &r, &none).memory(MemId(0)).unwrap();
    let e = store.put(DataId(3), Arc::new(vec![1u8; 8]), kairos_runtime::Bytes(8)).unwrap_err();
    assert!(e.to_string().contains("files only"), "{e}");
}
