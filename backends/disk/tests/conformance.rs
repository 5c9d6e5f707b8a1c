//! The disk backend passes the conformance suite: a file-backed memory read into host RAM
//! (the cpu backend's) over a disk channel.

use kairos_backend_conformance::Suite;
use kairos_runtime::Registry;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "disk", kind = "disk", capacity = "1 GiB" }, { name = "ram", kind = "host", capacity = "256 MiB" } ]
    compute = [ { name = "cpu", backend = "cpu", class = "core", memory = "ram" } ]
    channel = [ { from = "disk", to = "ram", kind = "disk", latency = "1 ms", bandwidth = "200 MB/s" } ]
"#;

#[test]
fn the_disk_backend_conforms() {
    let mut r = Registry::new();
    kairos_backend_disk::register(&mut r).unwrap();
    kairos_backend_cpu::register(&mut r).unwrap();
    Suite::new(r, SPEC).unwrap().check();
}
