//! A scene block as the renderer holds it: the kernel (triangles in BVH order, their BVH) and
//! the shading data of each triangle in the same order. One block is one data block of the
//! runtime, replicable, homed wherever the cluster spec's memories `hold` the scene.

use crate::kernel::Block;
use crate::partition::Part;
use crate::scene::Scene;
use glam::Vec3;
use std::io::Read;

#[derive(Debug, Clone)]
pub struct SceneBlock {
    pub index: usize,
    pub kernel: Block,
    /// Material per triangle, BVH order.
    pub material: Vec<u16>,
}

impl SceneBlock {
    pub fn build(scene: &Scene, index: usize, part: &Part) -> SceneBlock {
        let kernel = Block::build(&scene.mesh, part);
        let material = kernel.ids().iter().map(|&t| scene.material_of[t as usize]).collect();
        SceneBlock { index, kernel, material }
    }

    /// A block of loose triangles: corners, ids and materials, in any order.
    pub fn from_triangles(index: usize, corners: &[[Vec3; 3]], ids: &[u32], materials: &[u16]) -> SceneBlock {
        let (kernel, order) = Block::from_triangles(corners, ids);
        let material = order.iter().map(|&i| materials[i]).collect();
        SceneBlock { index, kernel, material }
    }

    /// What the block costs to hold in memory: triangles, BVH, ids and materials.
    pub fn bytes(&self) -> u64 {
        self.kernel.heap_bytes() + self.material.len() as u64 * 2 + std::mem::size_of::<SceneBlock>() as u64
    }

    /// The unit geometric normal of the block's triangle `local` (BVH order), from its
    /// winding: computed where a ray hits, not kept per triangle.
    pub fn normal(&self, local: usize) -> Vec3 {
        let [a, b, c] = self.kernel.corners(local);
        (b - a).cross(c - a).normalize()
    }

    /// The block-store encoding: the kernel's, then one u16 material per triangle.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.bytes() as usize);
        self.kernel.encode(&mut out);
        out.extend_from_slice(bytemuck::cast_slice(&self.material));
        out
    }

    /// Reads what [`SceneBlock::encode`] wrote, from at most `max_bytes`; materials must be
    /// below `materials`.
    pub fn read(index: usize, r: &mut dyn Read, materials: usize, max_bytes: u64) -> Result<SceneBlock, String> {
        let kernel = Block::read(r, max_bytes)?;
        let n = kernel.len();
        let mut material = vec![0u16; n];
        r.read_exact(bytemuck::cast_slice_mut(&mut material)).map_err(|e| format!("the materials: {e}"))?;
        if let Some(m) = material.iter().find(|&&m| m as usize >= materials) {
            return Err(format!("material {m} does not exist ({materials} in the manifest)"));
        }
        Ok(SceneBlock { index, kernel, material })
    }
}
