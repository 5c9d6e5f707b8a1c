// Closest-hit and any-hit traversal of a block in its device layout (device/layout.rs):
// one invocation per ray. Binding 0: the block's words; 1: rays (8 words each); 2: the
// output, 2 words a ray (t, local triangle or MISS) for `closest`, 1 (0 or 1) for `occluded`.

@group(0) @binding(0) var<storage, read> blk: array<u32>;
@group(0) @binding(1) var<storage, read> rays: array<u32>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

const LEAF: u32 = 0x80000000u;
const MISS: u32 = 0xFFFFFFFFu;
const STACK: u32 = 64u;

fn v3(at: u32) -> vec3<f32> {
    return vec3<f32>(bitcast<f32>(blk[at]), bitcast<f32>(blk[at + 1u]), bitcast<f32>(blk[at + 2u]));
}

fn r3(at: u32) -> vec3<f32> {
    return vec3<f32>(bitcast<f32>(rays[at]), bitcast<f32>(rays[at + 1u]), bitcast<f32>(rays[at + 2u]));
}

fn hits_box(lo: vec3<f32>, hi: vec3<f32>, o: vec3<f32>, inv: vec3<f32>, tmin: f32, tmax: f32) -> bool {
    let t0 = (lo - o) * inv;
    let t1 = (hi - o) * inv;
    let a = min(t0, t1);
    let b = max(t0, t1);
    let near = max(max(max(a.x, a.y), a.z), tmin);
    let far = min(min(min(b.x, b.y), b.z), tmax);
    return near <= far;
}

// Möller–Trumbore; a negative result is a miss.
fn triangle(at: u32, o: vec3<f32>, d: vec3<f32>, tmin: f32, tmax: f32) -> f32 {
    let v0 = v3(at);
    let e1 = v3(at + 4u);
    let e2 = v3(at + 8u);
    let p = cross(d, e2);
    let det = dot(e1, p);
    if (det == 0.0) {
        return -1.0;
    }
    let inv = 1.0 / det;
    let s = o - v0;
    let u = dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) {
        return -1.0;
    }
    let q = cross(s, e1);
    let v = dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) {
        return -1.0;
    }
    let t = dot(e2, q) * inv;
    if (t > tmin && t < tmax) {
        return t;
    }
    return -1.0;
}

// The nearest (or, with `any`, the first found) hit: (t, local) or (tmax, MISS).
fn traverse(r: u32, any: bool) -> vec2<u32> {
    let o = r3(r * 8u);
    let tmin = bitcast<f32>(rays[r * 8u + 3u]);
    let d = r3(r * 8u + 4u);
    var limit = bitcast<f32>(rays[r * 8u + 7u]);
    var best = MISS;
    if (blk[1] == 0u) {
        return vec2<u32>(bitcast<u32>(limit), MISS);
    }
    let nodes_at = blk[2];
    let tris_at = blk[3];
    // A zero direction component would give 0 * inf = NaN in the slab test.
    let dd = select(d, vec3<f32>(1e-30), abs(d) < vec3<f32>(1e-30));
    let inv = vec3<f32>(1.0) / dd;
    var stack: array<u32, STACK>;
    var sp = 1u;
    stack[0] = 0u;
    loop {
        if (sp == 0u) {
            break;
        }
        sp = sp - 1u;
        let n = nodes_at + stack[sp] * 8u;
        if (!hits_box(v3(n), v3(n + 4u), o, inv, tmin, limit)) {
            continue;
        }
        let a = blk[n + 3u];
        let b = blk[n + 7u];
        if ((b & LEAF) == 0u) {
            if (sp + 2u <= STACK) {
                stack[sp] = a;
                stack[sp + 1u] = b;
                sp = sp + 2u;
            }
            continue;
        }
        let end = a + (b & ~LEAF);
        for (var k = a; k < end; k = k + 1u) {
            let t0 = tris_at + k * 12u;
            let t = triangle(t0, o, d, tmin, limit);
            if (t >= 0.0) {
                limit = t;
                best = blk[t0 + 3u];
                if (any) {
                    return vec2<u32>(bitcast<u32>(limit), best);
                }
            }
        }
    }
    return vec2<u32>(bitcast<u32>(limit), best);
}

@compute @workgroup_size(64)
fn closest(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = id.x + id.y * groups.x * 64u;
    if (r >= arrayLength(&rays) / 8u) {
        return;
    }
    let h = traverse(r, false);
    out[r * 2u] = h.x;
    out[r * 2u + 1u] = h.y;
}

@compute @workgroup_size(64)
fn occluded(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = id.x + id.y * groups.x * 64u;
    if (r >= arrayLength(&rays) / 8u) {
        return;
    }
    out[r] = select(0u, 1u, traverse(r, true).y != MISS);
}
