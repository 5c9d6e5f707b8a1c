//! Ray queues as structure-of-arrays buffers: one array per field, so a kernel streams the
//! fields it reads and a device backend can upload them as they are. Queues are mergeable
//! data blocks: merging appends every array.

use glam::Vec3;
use kairos_runtime::Payload;
use std::sync::Arc;

/// Appends with at most 10% spare capacity (not `Vec`'s doubling): a queue's declared bytes
/// (`RAY_BYTES` a ray) must bound what it holds, merged many times over.
fn append_tight<T: Copy>(v: &mut Vec<T>, more: &[T]) {
    let need = v.len() + more.len();
    if v.capacity() < need {
        v.reserve_exact(need + need / 10 - v.len());
    }
    v.extend_from_slice(more);
}

/// Declares a SoA queue of `$item` with one `Vec` per field, and its push/get/append.
macro_rules! soa {
    ($(#[$m:meta])* $queue:ident of $item:ident { $($(#[$fm:meta])* $field:ident: $ty:ty),* $(,)? }) => {
        /// One element of the queue, as kernels build and read it.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $item { $($(#[$fm])* pub $field: $ty),* }

        $(#[$m])*
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct $queue { $($(#[$fm])* pub $field: Vec<$ty>),* }

        impl $queue {
            pub fn len(&self) -> usize {
                soa!(@first self $($field)*).len()
            }
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }
            pub fn push(&mut self, r: $item) {
                $(self.$field.push(r.$field);)*
            }
            pub fn get(&self, i: usize) -> $item {
                $item { $($field: self.$field[i]),* }
            }
            pub fn append(&mut self, other: &$queue) {
                $(append_tight(&mut self.$field, &other.$field);)*
            }
            pub fn iter(&self) -> impl Iterator<Item = $item> + '_ {
                (0..self.len()).map(|i| self.get(i))
            }
            pub fn with_capacity(n: usize) -> $queue {
                $queue { $($field: Vec::with_capacity(n)),* }
            }
            /// The elements at `idx`, in that order: one pass per field.
            pub fn gather(&self, idx: &[u32]) -> $queue {
                $queue { $($field: idx.iter().map(|&i| self.$field[i as usize]).collect()),* }
            }
        }
    };
    (@first $s:ident $f:ident $($rest:ident)*) => { $s.$f };
}

soa! {
    /// Path rays: camera rays and bounces, travelling from block to block until their hit is
    /// final, then waiting in a hit queue to be shaded.
    Rays of PathRay {
        client: u16,
        pixel: u32,
        sample: u32,
        /// Segments traced so far, this one included.
        depth: u32,
        origin: Vec3,
        dir: Vec3,
        throughput: Vec3,
        /// Solid-angle density with which the last bounce chose this direction (0 for camera
        /// rays), for weighting emission it hits against next-event estimation.
        bsdf_pdf: f32,
        /// The block the ray is at, with its entry distance: blocks are visited in order of
        /// (entry, index), the next one found from the bounds when needed.
        at_entry: f32,
        at_block: u16,
        /// The nearest hit so far (infinite: none), its geometric normal and material.
        hit_t: f32,
        hit_normal: Vec3,
        hit_material: u16,
        /// Completion tokens the ray holds for its client's frame (see `Splats::closed`).
        tokens: u64,
    }
}

soa! {
    /// Shadow rays of next-event estimation, carrying the contribution they add if unblocked.
    Shadows of ShadowRay {
        client: u16,
        pixel: u32,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        contribution: Vec3,
        at_entry: f32,
        at_block: u16,
        tokens: u64,
    }
}

/// What jobs send one client's film: contributions, paths that ended, rays shot, and the
/// completion tokens of the rays that ended.
///
/// Completion: every sample starts with [`TOKENS_PER_SAMPLE`] tokens, carried by its rays;
/// a ray that spawns a shadow ray gives it one, a shading event that splats keeps one for
/// its splats, and a ray that ends returns what it holds. Every splats block that adds
/// anything returns at least one token, so a film that has received all of its client's
/// tokens has received every contribution, whatever order the splats arrived in.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Splats {
    pub add: Vec<(u32, Vec3)>,
    pub finished: u64,
    pub rays: u64,
    pub closed: u128,
}

/// Tokens per sample: each shading event uses at most two, so a path would need ~5·10¹¹
/// bounces to run out.
pub const TOKENS_PER_SAMPLE: u64 = 1 << 40;

impl Splats {
    pub fn is_empty(&self) -> bool {
        self.add.is_empty() && self.finished == 0 && self.rays == 0 && self.closed == 0
    }
    fn append(&mut self, o: &Splats) {
        append_tight(&mut self.add, &o.add);
        self.finished += o.finished;
        self.rays += o.rays;
        self.closed += o.closed;
    }
}

/// Merges mergeable payloads of one type by appending the later into the first, reusing the
/// first's buffers when nobody else holds them.
fn merge_with<T: Clone + Default + Send + Sync + 'static>(parts: Vec<Payload>, append: fn(&mut T, &T)) -> Payload {
    let mut it = parts.into_iter();
    let Some(first) = it.next() else { return Arc::new(T::default()) };
    let first = first.downcast::<T>().expect("mergeable blocks of one class hold one type");
    let mut all = Arc::try_unwrap(first).unwrap_or_else(|shared| (*shared).clone());
    for p in it {
        append(&mut all, p.downcast_ref::<T>().expect("mergeable blocks of one class hold one type"));
    }
    Arc::new(all)
}

pub fn merge_rays(parts: Vec<Payload>) -> Payload {
    merge_with::<Rays>(parts, Rays::append)
}
pub fn merge_shadows(parts: Vec<Payload>) -> Payload {
    merge_with::<Shadows>(parts, Shadows::append)
}
pub fn merge_splats(parts: Vec<Payload>) -> Payload {
    merge_with::<Splats>(parts, Splats::append)
}
pub fn merge_partials(parts: Vec<Payload>) -> Payload {
    merge_with::<Partial>(parts, Partial::append)
}

/// What one or more nodes' films of a client's frame held, on its way to compose: their
/// sums, and how many films they are.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Partial {
    pub sum: Vec<[f64; 3]>,
    pub finished: u64,
    pub rays: u64,
    pub films: u32,
}

impl Partial {
    pub fn append(&mut self, o: &Partial) {
        if self.sum.is_empty() {
            self.sum = vec![[0.0; 3]; o.sum.len()];
        }
        for (s, x) in self.sum.iter_mut().zip(&o.sum) {
            for k in 0..3 {
                s[k] += x[k];
            }
        }
        self.finished += o.finished;
        self.rays += o.rays;
        self.films += o.films;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_appends_every_field() {
        let ray = |i: u32| ShadowRay {
            client: 1,
            pixel: i,
            origin: Vec3::splat(i as f32),
            dir: Vec3::X,
            tmax: 2.0,
            contribution: Vec3::ONE,
            at_entry: 0.5,
            at_block: i as u16,
            tokens: 1,
        };
        let (mut a, mut b) = (Shadows::default(), Shadows::default());
        a.push(ray(0));
        b.push(ray(1));
        b.push(ray(2));
        let m = merge_shadows(vec![Arc::new(a), Arc::new(b)]);
        let m = m.downcast_ref::<Shadows>().unwrap();
        assert_eq!(m.len(), 3);
        assert_eq!(m.iter().map(|r| r.pixel).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert_eq!(m.get(2), ray(2));
        let g = m.gather(&[2, 0]);
        assert_eq!((g.len(), g.get(0), g.get(1)), (2, ray(2), ray(0)));
    }
}
