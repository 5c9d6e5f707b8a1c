//! The embedded default scene: a Cornell box holding the Stanford bunny (shipped in
//! `assets/`, no download at run time).

use super::{Material, Scene};
use crate::camera::{Camera, CameraError, FovAxis};
use crate::mesh::Mesh;
use glam::Vec3;

/// The Cornell box with the bunny: walls of Mitsuba's `cbox` reflectances, a ceiling light
/// of radiance (17, 12, 4), the bunny on the floor; 40° horizontal field of view.
pub fn default_scene(width: u32, height: u32) -> Result<Scene, CameraError> {
    let white = Material::diffuse(Vec3::new(0.725, 0.71, 0.68));
    let red = Material::diffuse(Vec3::new(0.63, 0.065, 0.05));
    let green = Material::diffuse(Vec3::new(0.14, 0.45, 0.091));
    let light = Material::emitter(Vec3::new(17.0, 12.0, 4.0));
    let bunny_mat = Material::diffuse(Vec3::new(0.6, 0.6, 0.55));
    let materials = vec![white, red, green, light, bunny_mat];

    let mut mesh = Mesh::default();
    let mut material_of = Vec::new();
    let mut quad = |corners: [Vec3; 4], m: u16| {
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(corners);
        mesh.triangles.push([base, base + 1, base + 2]);
        mesh.triangles.push([base, base + 2, base + 3]);
        material_of.extend([m, m]);
    };
    let v = Vec3::new;
    quad([v(-1.0, 0.0, -1.0), v(1.0, 0.0, -1.0), v(1.0, 0.0, 1.0), v(-1.0, 0.0, 1.0)], 0); // floor
    quad([v(-1.0, 2.0, -1.0), v(-1.0, 2.0, 1.0), v(1.0, 2.0, 1.0), v(1.0, 2.0, -1.0)], 0); // ceiling
    quad([v(-1.0, 0.0, -1.0), v(-1.0, 2.0, -1.0), v(1.0, 2.0, -1.0), v(1.0, 0.0, -1.0)], 0); // back
    quad([v(-1.0, 0.0, -1.0), v(-1.0, 0.0, 1.0), v(-1.0, 2.0, 1.0), v(-1.0, 2.0, -1.0)], 1); // left, red
    quad([v(1.0, 0.0, -1.0), v(1.0, 2.0, -1.0), v(1.0, 2.0, 1.0), v(1.0, 0.0, 1.0)], 2); // right, green
    // The light faces down: its winding gives a -y normal.
    quad([v(-0.25, 1.98, -0.25), v(0.25, 1.98, -0.25), v(0.25, 1.98, 0.25), v(-0.25, 1.98, 0.25)], 3);

    let (bunny, _) =
        crate::mesh::ply::parse("assets/bunny.ply".as_ref(), include_bytes!("../../assets/bunny.ply")).expect("the shipped bunny is valid");
    let (lo, hi) = bunny.bounds();
    let scale = 1.1 / (hi - lo).max_element();
    let centre = Vec3::new((lo.x + hi.x) * 0.5, lo.y, (lo.z + hi.z) * 0.5);
    let base = mesh.positions.len() as u32;
    mesh.positions.extend(bunny.positions.iter().map(|&p| (p - centre) * scale + v(0.0, 0.0, -0.1)));
    mesh.triangles.extend(bunny.triangles.iter().map(|t| t.map(|i| i + base)));
    material_of.extend(std::iter::repeat_n(4u16, bunny.triangles.len()));

    let camera = Camera::look_at(v(0.0, 1.0, 3.9), v(0.0, 1.0, 0.0), Vec3::Y, 40.0, FovAxis::X, width, height)?;
    Ok(Scene::new(mesh, material_of, materials, camera))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scene_has_a_downward_light_and_the_bunny() {
        let s = default_scene(64, 64).unwrap();
        assert!(s.mesh.triangles.len() > 3674);
        assert_eq!(s.lights.triangles.len(), 2);
        assert!((s.lights.area - 0.25).abs() < 1e-6);
        let (_, n, le) = s.lights.sample(0.3, 0.6, 0.2).unwrap();
        assert!((n - Vec3::NEG_Y).length() < 1e-6, "{n}");
        assert_eq!(le, Vec3::new(17.0, 12.0, 4.0));
        let (lo, hi) = s.mesh.bounds();
        assert!(lo.cmpge(Vec3::new(-1.0, 0.0, -1.0)).all() && hi.cmple(Vec3::new(1.0, 2.0, 1.0)).all());
    }

    #[test]
    fn light_samples_are_uniform_over_the_area() {
        let s = default_scene(8, 8).unwrap();
        let n = 20_000;
        let mut left = 0;
        for i in 0..n {
            let (p, _, _) =
                s.lights.sample((i as f32 + 0.5) / n as f32, ((i * 7919) % n) as f32 / n as f32, ((i * 104729) % n) as f32 / n as f32).unwrap();
            assert!(p.x.abs() <= 0.25 + 1e-5 && p.z.abs() <= 0.25 + 1e-5);
            if p.x < 0.0 {
                left += 1;
            }
        }
        assert!((left as f32 / n as f32 - 0.5).abs() < 0.02, "{left} of {n} on the left half");
    }
}
