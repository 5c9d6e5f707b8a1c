//! No file can make a reader panic. Every reader of user files (OBJ, MTL, PLY, glTF/GLB,
//! Mitsuba XML, kairos TOML, cluster specs, experiment files, block store manifests and
//! blocks) gets real files mutated the ways files break: bytes flipped, files cut short,
//! lines lost, doubled or swapped, numbers replaced by extremes (0, -1, 2³², NaN, 1e39, ...).
//! Each reader must return (an error or a result), and what a mesh reader accepts must
//! survive the rest of the way: blocks, BVHs and rays traced through them.
//!
//! `PROPTEST_CASES` sets the cases per reader (default 256), `PROPTEST_RNG_SEED` another
//! seed than the fixed one CI uses; the closing note of issue 11 gives the counts run. Run
//! it in the debug profile too: its overflow checks catch sums a file can overflow.

use glam::Vec3;
use kairos_pathtracer::mesh::{Mesh, gltf, obj, ply};
use kairos_pathtracer::scene::{mitsuba, toml_scene};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Numbers as broken files hold them.
const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "3",
    "7",
    "255",
    "256",
    "65535",
    "65536",
    "2147483647",
    "-2147483648",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "99999999999999999999999",
    "1e39",
    "-1e39",
    "3.4e38",
    "1e-45",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "-0",
    "0.5",
    "",
];

/// One way a file breaks; the numbers pick where and what.
#[derive(Clone, Debug)]
struct Mutation {
    kind: u8,
    at: u32,
    what: u32,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (0u8..8, any::<u32>(), any::<u32>()).prop_map(|(kind, at, what)| Mutation { kind, at, what })
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..5)
}

/// Byte ranges of maximal runs of `[0-9.eE+-]` that hold a digit.
fn numbers(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() || b[i] == b'-' {
            let s = i;
            while i < b.len() && (b[i].is_ascii_digit() || b"-+.eE".contains(&b[i])) {
                i += 1;
            }
            if b[s..i].iter().any(u8::is_ascii_digit) {
                out.push((s, i));
            }
        } else {
            i += 1;
        }
    }
    out
}

fn lines(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            out.push((s, i + 1));
            s = i + 1;
        }
    }
    if s < b.len() {
        out.push((s, b.len()));
    }
    out
}

fn mutate(seed: &[u8], ms: &[Mutation]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for m in ms {
        if b.is_empty() {
            break;
        }
        let at = m.at as usize;
        match m.kind {
            0 => {
                let i = at % b.len();
                b[i] = m.what as u8;
            }
            1 => b.truncate(at % b.len()),
            2..=4 => {
                let ls = lines(&b);
                let (s, e) = ls[at % ls.len()];
                let line = b[s..e].to_vec();
                match m.kind {
                    2 => {
                        b.drain(s..e);
                    }
                    3 => {
                        b.splice(s..s, line);
                    }
                    _ => {
                        let (s2, e2) = ls[m.what as usize % ls.len()];
                        if (s2, e2) != (s, e) {
                            let other = b[s2..e2].to_vec();
                            let (first, second) = if s < s2 { ((s, e, other), (s2, e2, line)) } else { ((s2, e2, line), (s, e, other)) };
                            b.splice(second.0..second.1, second.2);
                            b.splice(first.0..first.1, first.2);
                        }
                    }
                }
            }
            5 | 6 => {
                let ns = numbers(&b);
                if ns.is_empty() {
                    continue;
                }
                let (s, e) = ns[at % ns.len()];
                let x = EXTREMES[m.what as usize % EXTREMES.len()].as_bytes().to_vec();
                b.splice(s..e, x);
            }
            _ => {
                let i = at % (b.len() + 1);
                let x = EXTREMES[m.what as usize % EXTREMES.len()].as_bytes().to_vec();
                b.splice(i..i, x);
            }
        }
    }
    b
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// What a mesh reader accepted goes on as a render would take it: two blocks with their
/// BVHs, and rays through each.
fn exercise(mesh: &Mesh) {
    let parts = kairos_pathtracer::partition::partition(mesh, 2);
    let (lo, hi) = mesh.bounds();
    for p in &parts {
        let b = kairos_pathtracer::kernel::Block::build(mesh, p);
        for k in 0..16 {
            let t = (k as f32 + 0.5) / 16.0;
            let o = lo + (hi - lo) * Vec3::new(t, 1.0 - t, 0.5) - Vec3::Z;
            let d = Vec3::new(t - 0.5, 0.3, 1.0).normalize();
            let _ = b.closest(o, d, 0.0, f32::INFINITY);
            let _ = b.occluded(o, d, 0.0, f32::INFINITY);
        }
    }
}

const OBJ: &str = "# exported\nmtllib cube.mtl\no cube\ng side\nv -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\ns 1\nusemtl red\nf 1/1/1 2/2/1 3/3/1 4/1/1\nf 5//1 6//1 7//1 8//1\nusemtl lamp\nf -8 -7 -3\nf 2 6 7 3\nl 1 2\n\
usemtl nowhere\nf 4 3 7 8\n";
const MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\nKs 0.1 0.1 0.1\nNs 10\nnewmtl lamp\nKd 0 0 0\nKe 5 5 5\nillum 2\n";

fn read_obj(obj_text: &str, mtl_text: &str) -> bool {
    let lib = |name: &str| Ok((PathBuf::from(name), mtl_text.to_string()));
    let Ok(o) = obj::parse(Path::new("fuzz.obj"), obj_text, &lib) else { return false };
    assert_eq!(o.material_of.len(), o.mesh.triangles.len());
    assert!(o.material_of.iter().all(|&m| (m as usize) < o.materials.len()));
    exercise(&o.mesh);
    true
}

fn bunny() -> &'static [u8] {
    include_bytes!("../assets/bunny.ply")
}

fn ascii_ply() -> Vec<u8> {
    let mut s = String::from(
        "ply\nformat ascii 1.0\ncomment fuzz\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n\
         element face 3\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\nend_header\n",
    );
    s += "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n0.5 0.5 1 5\n4 0 1 2 3 2 0.5 0.5\n3 0 1 4 0\n3 1 2 4 1 0.25\n";
    s.into_bytes()
}

fn read_ply(bytes: &[u8]) -> bool {
    let Ok((m, _)) = ply::parse(Path::new("fuzz.ply"), bytes) else { return false };
    exercise(&m);
    true
}

/// A quad (two u16-indexed triangles) and its binary buffer.
fn quad_bin() -> Vec<u8> {
    let mut bin = Vec::new();
    for p in [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    bin
}

/// The quad in a node moved by +2 in x, a material and a camera; `buffer` is the buffer's
/// JSON object.
fn gltf_document(buffer: &str) -> String {
    format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0, 2]}}],
"nodes": [{{"translation": [2, 0, 0], "children": [1]}}, {{"mesh": 0}}, {{"camera": 0, "translation": [0, 0, 5]}}],
"cameras": [{{"type": "perspective", "perspective": {{"yfov": 0.7, "znear": 0.01}}}}],
"materials": [{{"pbrMetallicRoughness": {{"baseColorFactor": [0.1, 0.2, 0.3, 1]}}, "emissiveFactor": [1, 1, 1], "doubleSided": true}}],
"meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0, "mode": 4}}]}}],
"buffers": [{buffer}],
"bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48, "byteStride": 12}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}],
"accessors": [{{"bufferView": 0, "byteOffset": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]}},
              {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#
    )
}

/// The glTF, its buffer a data URI.
fn gltf_json() -> String {
    use base64::Engine as _;
    let bin = quad_bin();
    let uri = format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin));
    gltf_document(&format!(r#"{{"byteLength": {}, "uri": "{uri}"}}"#, bin.len()))
}

/// The GLB's JSON chunk: its buffer is the binary chunk.
fn glb_json() -> String {
    gltf_document(&format!(r#"{{"byteLength": {}}}"#, quad_bin().len()))
}

/// A GLB of a JSON chunk and the quad's binary chunk.
fn glb(json: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut bin = quad_bin();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

fn read_gltf(path: &str, bytes: &[u8]) -> bool {
    let Ok(g) = gltf::parse(Path::new(path), bytes) else { return false };
    for (m, _, mat) in &g.parts {
        assert!(mat.is_none_or(|i| i < g.materials.len()));
        exercise(m);
    }
    true
}

fn read_file(p: &str) -> Vec<u8> {
    std::fs::read(root().join(p)).unwrap()
}

/// A scene file parsed where it lives, so the meshes it names are found.
fn read_xml(name: &str, bytes: &[u8]) -> bool {
    mitsuba::parse(&root().join("scenes").join(name), &text(bytes), &[]).is_ok()
}

fn read_toml(name: &str, bytes: &[u8]) -> bool {
    toml_scene::parse(&root().join("scenes").join(name), &text(bytes)).is_ok()
}

fn read_cluster(name: &str, bytes: &[u8]) -> bool {
    let registry = kairos_pathtracer::registry();
    let Ok(spec) = kairos_runtime::ClusterSpec::parse(&text(bytes), &root().join("specs/clusters").join(name), &registry) else { return false };
    let _ = spec.summary(&registry);
    true
}

fn scratch(what: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kairos-fuzz-{}-{what}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read_experiment(bytes: &[u8]) -> bool {
    let d = scratch("experiment");
    let p = d.join("e.toml");
    std::fs::write(&p, bytes).unwrap();
    kairos_pathtracer::experiment::load(&p).is_ok()
}

/// A small store (the Cornell box in four blocks), built once.
fn store() -> &'static (PathBuf, Vec<u8>) {
    static STORE: std::sync::OnceLock<(PathBuf, Vec<u8>)> = std::sync::OnceLock::new();
    STORE.get_or_init(|| {
        let dir = scratch("store").join("box.store");
        let scene = kairos_pathtracer::scene::load(&root().join("scenes/cornell-box.xml"), &[]).unwrap();
        kairos_pathtracer::store::build(&scene, Path::new("cornell-box.xml"), 4, &dir, &|_, _| {}).unwrap();
        let manifest = std::fs::read(dir.join("manifest.json")).unwrap();
        (dir, manifest)
    })
}

/// Opens a copy of the store whose manifest is `manifest` and reads every block it names;
/// a block accepted is traced through.
fn read_store(manifest: &[u8], block0: Option<&[u8]>) -> bool {
    let (dir, _) = store();
    let copy = scratch(&format!("copy-{:?}", std::thread::current().id()));
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    std::fs::write(copy.join("manifest.json"), manifest).unwrap();
    if let Some(b) = block0 {
        std::fs::write(copy.join("block-00000.kblk"), b).unwrap();
    }
    let Ok(m) = kairos_pathtracer::store::open(&copy) else { return false };
    let mut all = m.view().is_ok();
    let _ = m.summary();
    for i in 0..m.blocks.len().min(8) {
        let block = kairos_pathtracer::store::load_block(&copy, &m, i);
        all &= block.is_ok();
        if let Ok(b) = block {
            for k in 0..8 {
                let d = Vec3::new(k as f32 - 3.5, 1.0, 0.5).normalize();
                let _ = b.kernel.closest(Vec3::new(0.0, 1.0, 0.5), d, 0.0, f32::INFINITY);
                let _ = b.kernel.occluded(Vec3::new(0.0, 1.0, 0.5), d, 0.0, f32::INFINITY);
            }
        }
    }
    all
}

/// A block file mutated, with the manifest's size and CRC-32 made to match it, so the
/// reader's own checks (counts, BVH indices) are what stands between it and a traversal.
fn read_block_with_matching_crc(block: &[u8]) -> bool {
    let (_, manifest) = store();
    let mut m: serde_json::Value = serde_json::from_slice(manifest).unwrap();
    m["blocks"][0]["file_bytes"] = block.len().into();
    m["blocks"][0]["crc32"] = crc32fast::hash(block).into();
    read_store(&serde_json::to_vec(&m).unwrap(), Some(block))
}

fn block0() -> Vec<u8> {
    std::fs::read(store().0.join("block-00000.kblk")).unwrap()
}

/// Runs `read` on `cases` inputs from `inputs` (proptest: `PROPTEST_CASES`, default 256), a
/// panic failing the test with its smallest input; says how many inputs were accepted, so
/// a run that rejects everything (a seed broken beyond reading) is seen.
fn fuzz<S: Strategy>(name: &str, inputs: S, read: impl Fn(S::Value) -> bool) {
    let accepted = std::sync::atomic::AtomicUsize::new(0);
    let cases = std::sync::atomic::AtomicUsize::new(0);
    // A fixed seed unless PROPTEST_RNG_SEED names another: CI runs the same inputs every
    // time, and a long run with other seeds looks further.
    let seeded = std::env::var("PROPTEST_RNG_SEED").is_ok();
    let config = ProptestConfig { failure_persistence: None, ..ProptestConfig::default() };
    let config = if seeded { config } else { ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..config } };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    runner
        .run(&inputs, |v| {
            cases.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if read(v) {
                accepted.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let (n, ok) = (cases.into_inner(), accepted.into_inner());
    eprintln!("{name}: {n} mutated inputs, {ok} read, {} refused with an error, none panicked", n - ok);
    assert!(ok > 0 && ok < n, "{name}: a fuzz whose inputs are all read or all refused tests little ({ok} of {n} read)");
}

#[test]
fn obj_files_never_panic() {
    fuzz("OBJ", mutations(), |ms| read_obj(&text(&mutate(OBJ.as_bytes(), &ms)), MTL));
}

#[test]
fn mtl_files_never_panic() {
    fuzz("MTL", mutations(), |ms| read_obj(OBJ, &text(&mutate(MTL.as_bytes(), &ms))));
}

#[test]
fn ply_files_never_panic() {
    fuzz("PLY", (mutations(), any::<bool>()), |(ms, binary)| {
        let seed = if binary { bunny().to_vec() } else { ascii_ply() };
        read_ply(&mutate(&seed, &ms))
    });
}

#[test]
fn gzipped_ply_files_never_panic() {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, &ascii_ply()).unwrap();
    let seed = gz.finish().unwrap();
    fuzz("PLY (gzip)", mutations(), |ms| read_ply(&mutate(&seed, &ms)));
}

#[test]
fn gltf_files_never_panic() {
    fuzz("glTF", mutations(), |ms| read_gltf("fuzz.gltf", &mutate(gltf_json().as_bytes(), &ms)));
}

#[test]
fn glb_files_never_panic() {
    fuzz("GLB", (mutations(), any::<bool>()), |(ms, in_json)| {
        let bytes = if in_json { glb(&mutate(glb_json().as_bytes(), &ms)) } else { mutate(&glb(glb_json().as_bytes()), &ms) };
        read_gltf("fuzz.glb", &bytes)
    });
}

#[test]
fn mitsuba_xml_files_never_panic() {
    fuzz("Mitsuba XML", (mutations(), 0usize..2), |(ms, which)| {
        let name = ["cornell-box.xml", "bunny-sky.xml"][which];
        read_xml(name, &mutate(&read_file(&format!("scenes/{name}")), &ms))
    });
}

#[test]
fn toml_scene_files_never_panic() {
    fuzz("TOML scene", mutations(), |ms| read_toml("cornell-box.toml", &mutate(&read_file("scenes/cornell-box.toml"), &ms)));
}

#[test]
fn cluster_specs_never_panic() {
    fuzz("cluster spec", (mutations(), 0usize..4), |(ms, which)| {
        let name = ["hpg17-fig7.toml", "hpg17-fig9.toml", "workstation.toml", "workstation-disk.toml"][which];
        read_cluster(name, &mutate(&read_file(&format!("specs/clusters/{name}")), &ms))
    });
}

#[test]
fn experiment_files_never_panic() {
    fuzz("experiment file", (mutations(), 0usize..4), |(ms, which)| {
        let name = ["fig8.toml", "stability.toml", "out-of-core.toml", "horizon.toml"][which];
        read_experiment(&mutate(&read_file(&format!("specs/experiments/{name}")), &ms))
    });
}

#[test]
fn store_manifests_never_panic() {
    fuzz("store manifest", mutations(), |ms| read_store(&mutate(&store().1, &ms), None));
}

#[test]
fn store_blocks_never_panic() {
    let seed = block0();
    fuzz("store block", (mutations(), any::<bool>()), |(ms, crc_matches)| {
        let b = mutate(&seed, &ms);
        if crc_matches { read_block_with_matching_crc(&b) } else { read_store(&store().1, Some(&b)) }
    });
}
