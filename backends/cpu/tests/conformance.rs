//! The cpu backend passes the conformance suite: two host memories, worker threads on
//! each, memcpy channels both ways.

use kairos_backend_conformance::Suite;
use kairos_runtime::Registry;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "ram", kind = "host", capacity = "64 MiB" }, { name = "ram2", kind = "host", capacity = "16 MiB" } ]
    compute = [ { name = "cpu", backend = "cpu", class = "core", count = 2, memory = "ram" },
                { name = "far", backend = "cpu", class = "core", memory = "ram2" } ]
    channel = [ { from = "ram", to = "ram2", kind = "memcpy", latency = "1 us", bandwidth = "10 GB/s", duplex = true } ]
"#;

#[test]
fn the_cpu_backend_conforms() {
    let mut r = Registry::new();
    kairos_backend_cpu::register(&mut r).unwrap();
    Suite::new(r, SPEC).unwrap().check();
}

#[test]
fn a_memcpy_channel_to_a_memory_host_code_cannot_read_is_refused() {
    let mut r = Registry::new();
    kairos_backend_cpu::register(&mut r).unwrap();
    r.add_known(kairos_runtime::Role::Memory, "gpu", "a device memory").unwrap();
    let spec = r#"
        [[node]]
        name = "n"
        memory = [ { name = "ram", kind = "host", capacity = "1 GiB" }, { name = "vram", kind = "gpu", capacity = "1 GiB" } ]
        compute = [ { name = "cpu", backend = "cpu", class = "core", memory = "ram" } ]
        channel = [ { from = "ram", to = "vram", kind = "memcpy", latency = "1 us", bandwidth = "10 GB/s" } ]
    "#;
    let spec = kairos_runtime::ClusterSpec::parse(spec, "t.toml".as_ref(), &r).unwrap();
    let dcg = kairos_runtime::Dcg::from_spec(&spec);
    let mut o = kairos_runtime::exec::open::Opener::new(&dcg, &r, &spec.backend_options);
    let ram = o.memory(kairos_runtime::MemId(0)).unwrap();
    let vram = kairos_runtime::exec::store::HeapStore::default();
    let (tx, _rx) = crossbeam::channel::unbounded();
    let e = o.channel(kairos_runtime::ChanId(0), ram.as_ref(), &vram, tx).err().expect("refused").to_string();
    assert!(e.contains("n.vram") && e.contains("host memories"), "{e}");
}
