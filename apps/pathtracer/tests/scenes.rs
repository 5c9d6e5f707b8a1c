//! Scene files as users write them: the same scene in two formats renders the same image,
//! mesh files bring their materials and cameras, bad files are named, and a camera inside
//! geometry sees its inside.

use kairos_pathtracer::image_io::compare;
use kairos_pathtracer::render::{Image, RenderSettings, render};
use kairos_pathtracer::scene::{Scene, load};
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kairos-scenes-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn image(mut scene: Scene, res: u32, spp: u32) -> Image {
    scene.camera = scene.camera.resized(res, res).unwrap();
    let registry = kairos_pathtracer::registry();
    let spec = ClusterSpec::load(&root().join("specs/clusters/workstation.toml"), &registry).unwrap();
    let settings = RenderSettings { spp, blocks: 4, ..RenderSettings::default() };
    let opts = RunOptions { clock: ClockKind::Real, ..RunOptions::default() };
    let mut r = render(scene, settings, &spec, &registry, &opts).unwrap();
    assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
    r.images.swap_remove(0)
}

#[test]
fn the_toml_and_mitsuba_cornell_boxes_are_one_scene() {
    let t = load(&root().join("scenes/cornell-box.toml"), &[]).unwrap();
    let x = load(&root().join("scenes/cornell-box.xml"), &[]).unwrap();
    assert_eq!(t.mesh.triangles.len(), x.mesh.triangles.len());
    assert!((t.lights.area - x.lights.area).abs() < 1e-6 && (t.lights.area - 0.25).abs() < 1e-5);
    assert!((t.mesh.bounds().0 - x.mesh.bounds().0).abs().max_element() < 1e-6);
    let c = compare(&image(x, 16, 8), &image(t, 16, 8)).unwrap();
    assert!(c.rel_mse < 1e-8, "{c:?}");
}

#[test]
fn an_obj_brings_its_mtl_and_a_framing_camera() {
    let d = temp("obj");
    std::fs::write(d.join("m.mtl"), "newmtl floor\nKd 0.5 0.5 0.5\nnewmtl lamp\nKd 0 0 0\nKe 10 10 10\n").unwrap();
    let obj = "mtllib m.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nv -0.2 1 -0.2\nv -0.2 1 0.2\nv 0.2 1 0.2\nv 0.2 1 -0.2\n\
               usemtl floor\nf 4 3 2 1\nusemtl lamp\nf 8 7 6 5\nl 1 2\n";
    std::fs::write(d.join("room.obj"), obj).unwrap();
    let s = load(&d.join("room.obj"), &[]).unwrap();
    assert_eq!(s.mesh.triangles.len(), 4);
    assert_eq!(s.lights.triangles.len(), 2);
    assert!(s.warnings.iter().any(|w| w.contains("1 lines")), "{:?}", s.warnings);
    let img = image(s, 8, 4);
    assert!(img.rgb.iter().any(|p| p[0] > 0.0), "the lamp lights the floor");
    let toml = "[camera]\norigin = [0, 3, 3]\ntarget = [0, 0, 0]\nfov = 50\n[[shape]]\ntype = \"mesh\"\nfile = \"room.obj\"\n";
    std::fs::write(d.join("room.toml"), toml).unwrap();
    let s = load(&d.join("room.toml"), &[]).unwrap();
    assert_eq!(s.lights.triangles.len(), 2, "materials of the OBJ's MTL");
    // What OBJ tools do with a material or a library that is not there: warn, naming the
    // line, and give its faces the default grey.
    std::fs::write(d.join("gold.obj"), "mtllib m.mtl\nmtllib nowhere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl gold\nf 1 2 3\n").unwrap();
    let s = load(&d.join("gold.obj"), &[]).unwrap();
    let at = |line: usize| format!("{}:{line}: ", d.join("gold.obj").display());
    assert!(s.warnings.iter().any(|w| w.starts_with(&at(2)) && w.contains("nowhere.mtl")), "{:?}", s.warnings);
    assert!(s.warnings.iter().any(|w| w.starts_with(&at(6)) && w.contains("usemtl gold")), "{:?}", s.warnings);
    assert_eq!(s.materials[s.material_of[0] as usize].albedo, glam::Vec3::splat(0.5));
    let _ = std::fs::remove_dir_all(&d);
}

/// A bare mesh brings no light: it is shown under a constant white sky, which a mesh that
/// emits (an OBJ with `Ke`) does not get.
#[test]
fn a_bare_mesh_is_lit_by_a_default_environment() {
    let d = temp("bare");
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
               property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    std::fs::write(d.join("tri.ply"), ply).unwrap();
    let s = load(&d.join("tri.ply"), &[]).unwrap();
    assert_eq!(s.lights.environment, glam::Vec3::splat(kairos_pathtracer::scene::DEFAULT_ENVIRONMENT));
    let img = image(s, 8, 4);
    let mean = img.rgb.iter().map(|p| p[1] as f64).sum::<f64>() / img.rgb.len() as f64;
    assert!(mean > 0.3, "a bare mesh renders lit: mean {mean}");
    std::fs::write(d.join("lamp.mtl"), "newmtl lamp\nKd 0 0 0\nKe 4 4 4\n").unwrap();
    std::fs::write(d.join("lamp.obj"), "mtllib lamp.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl lamp\nf 1 2 3\n").unwrap();
    assert_eq!(load(&d.join("lamp.obj"), &[]).unwrap().lights.environment, glam::Vec3::ZERO);
    let _ = std::fs::remove_dir_all(&d);
}

/// Inside a closed cube whose walls reflect but do not emit, a lamp outside cannot be seen:
/// the image is black. Put the lamp inside and the walls light up. kairos renders what the
/// camera sees; camera rays start 1e-4 along their direction, as Mitsuba's near clip.
#[test]
fn a_camera_inside_geometry_sees_the_inside() {
    let d = temp("inside");
    let scene = |lamp_y: f32| {
        format!(
            "[camera]\norigin = [0, 0, 0]\ntarget = [0, 0, -1]\nfov = 90\n\
             [materials]\nwall = {{ albedo = [0.5, 0.5, 0.5] }}\nlamp = {{ albedo = [0, 0, 0], emission = [5, 5, 5] }}\n\
             [[shape]]\ntype = \"cube\"\nmaterial = \"wall\"\n\
             [[shape]]\ntype = \"rectangle\"\nmaterial = \"lamp\"\ntransform = {{ scale = 0.2, rotate = {{ axis = [1, 0, 0], angle = 90 }}, translate = [0, {lamp_y}, 0] }}\n"
        )
    };
    std::fs::write(d.join("outside.toml"), scene(3.0)).unwrap();
    std::fs::write(d.join("inside.toml"), scene(0.9)).unwrap();
    let dark = image(load(&d.join("outside.toml"), &[]).unwrap(), 8, 4);
    assert!(dark.rgb.iter().all(|p| *p == [0.0; 3]), "light from outside a closed cube leaked in");
    let lit = image(load(&d.join("inside.toml"), &[]).unwrap(), 8, 4);
    assert!(lit.rgb.iter().all(|p| p[1] > 0.0), "walls inside the cube must be lit");
    let _ = std::fs::remove_dir_all(&d);
}

fn kairos(args: &[&str], dir: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_kairos")).args(args).current_dir(dir).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn the_command_line_renders_scene_files_and_names_bad_ones() {
    let d = temp("cli");
    let out = d.join("box.pfm");
    let (code, stdout, err) = kairos(&["render", "scenes/cornell-box.xml", "--res", "16x16", "-D", "spp=2", "--out", out.to_str().unwrap()], &root());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("rendered 16x16 at 2 spp"), "the scene's spp comes through -D: {err}");
    assert_eq!(stdout.trim(), out.to_str().unwrap());
    for (name, text, want) in [
        ("bad.obj", "v 0 0 0\nv 1 0 x\n", "bad.obj: line 2: `x` is not a number"),
        ("bad.toml", "[camera]\norigin = 3\n", "bad.toml: 2:10:"),
        ("bad.xml", "<scene><shape type=\"cube\"/></scene>", "bad.xml: scene: no <sensor>"),
        ("empty.ply", "", "empty.ply: "),
        ("bad.gltf", "{}", "bad.gltf: file: not valid glTF"),
        ("scene.fbx", "", "unknown scene format"),
    ] {
        std::fs::write(d.join(name), text).unwrap();
        let (code, _, err) = kairos(&["render", name, "--res", "8x8", "--spp", "1", "--out", out.to_str().unwrap()], &d);
        assert_eq!(code, 1, "{name}: {err}");
        assert!(err.contains(want) && !err.contains("panicked"), "{name}: {err}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_block_store_renders_the_image_the_scene_file_does() {
    let d = temp("store");
    let store = d.join("box.store");
    let (code, _, err) = kairos(&["scene", "build", "scenes/cornell-box.xml", "--blocks", "6", "--out", store.to_str().unwrap()], &root());
    assert_eq!(code, 0, "{err}");
    let (code, info, err) = kairos(&["scene", "info", store.to_str().unwrap()], &root());
    assert_eq!(code, 0, "{err}");
    assert!(info.contains("3698 triangles in 6 blocks") && info.contains("2 emitting triangles"), "{info}");
    let (a, b) = (d.join("store.pfm"), d.join("file.pfm"));
    let common = ["--res", "16x16", "--spp", "4"];
    let (code, _, err) = kairos(&[&["render", store.to_str().unwrap(), "--out", a.to_str().unwrap()][..], &common].concat(), &root());
    assert_eq!(code, 0, "{err}");
    let (code, _, err) =
        kairos(&[&["render", "scenes/cornell-box.xml", "--blocks", "6", "--out", b.to_str().unwrap()][..], &common].concat(), &root());
    assert_eq!(code, 0, "{err}");
    let (ia, ib) = (kairos_pathtracer::image_io::read_pfm(&a).unwrap(), kairos_pathtracer::image_io::read_pfm(&b).unwrap());
    assert_eq!(ia.rgb, ib.rgb, "the store's blocks are the in-memory partition's");
    let (code, _, err) = kairos(&["render", store.to_str().unwrap(), "--blocks", "3"], &root());
    assert!(code == 1 && err.contains("fixed when it is built"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
