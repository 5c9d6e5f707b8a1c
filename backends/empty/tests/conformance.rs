//! The empty backend passes the conformance suite, save that its devices do not run
//! kernels (it finishes every job at once): every job still comes back once, in order.

use kairos_backend_conformance::Suite;
use kairos_runtime::Registry;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "a", kind = "empty", capacity = "32 MiB" }, { name = "b", kind = "empty", capacity = "32 MiB" } ]
    compute = [ { name = "x", backend = "empty", class = "none", count = 2, memory = "a" } ]
    channel = [ { from = "a", to = "b", kind = "empty", latency = "1 us", bandwidth = "10 GB/s", duplex = true } ]
"#;

#[test]
fn the_empty_backend_conforms() {
    let mut r = Registry::new();
    kairos_backend_empty::register(&mut r).unwrap();
    Suite::new(r, SPEC).unwrap().runs_kernels(false).check();
}
