// Closest-hit and any-hit traversal of a block in its device layout (device/layout.rs):
// one work item per ray; the same algorithm as trace.wgsl.

#define LEAF 0x80000000u
#define MISS 0xFFFFFFFFu
#define STACK 64

static float3 v3(__global const uint* w, uint at) {
    return (float3)(as_float(w[at]), as_float(w[at + 1]), as_float(w[at + 2]));
}

static bool hits_box(float3 lo, float3 hi, float3 o, float3 inv, float tmin, float tmax) {
    float3 t0 = (lo - o) * inv, t1 = (hi - o) * inv;
    float3 a = fmin(t0, t1), b = fmax(t0, t1);
    float near = fmax(fmax(fmax(a.x, a.y), a.z), tmin);
    float far = fmin(fmin(fmin(b.x, b.y), b.z), tmax);
    return near <= far;
}

static float triangle(__global const uint* blk, uint at, float3 o, float3 d, float tmin, float tmax) {
    float3 v0 = v3(blk, at), e1 = v3(blk, at + 4), e2 = v3(blk, at + 8);
    float3 p = cross(d, e2);
    float det = dot(e1, p);
    if (det == 0.0f) return -1.0f;
    float inv = 1.0f / det;
    float3 s = o - v0;
    float u = dot(s, p) * inv;
    if (u < 0.0f || u > 1.0f) return -1.0f;
    float3 q = cross(s, e1);
    float v = dot(d, q) * inv;
    if (v < 0.0f || u + v > 1.0f) return -1.0f;
    float t = dot(e2, q) * inv;
    return (t > tmin && t < tmax) ? t : -1.0f;
}

static uint2 traverse(__global const uint* blk, __global const uint* rays, uint r, bool any) {
    float3 o = v3(rays, r * 8);
    float tmin = as_float(rays[r * 8 + 3]);
    float3 d = v3(rays, r * 8 + 4);
    float limit = as_float(rays[r * 8 + 7]);
    uint best = MISS;
    if (blk[1] == 0) return (uint2)(as_uint(limit), MISS);
    uint nodes_at = blk[2], tris_at = blk[3];
    float3 dd = select(d, (float3)(1e-30f), isless(fabs(d), (float3)(1e-30f)));
    float3 inv = (float3)(1.0f) / dd;
    uint stack[STACK];
    uint sp = 1;
    stack[0] = 0;
    while (sp > 0) {
        sp--;
        uint n = nodes_at + stack[sp] * 8;
        if (!hits_box(v3(blk, n), v3(blk, n + 4), o, inv, tmin, limit)) continue;
        uint a = blk[n + 3], b = blk[n + 7];
        if ((b & LEAF) == 0) {
            if (sp + 2 <= STACK) {
                stack[sp] = a;
                stack[sp + 1] = b;
                sp += 2;
            }
            continue;
        }
        uint end = a + (b & ~LEAF);
        for (uint k = a; k < end; k++) {
            uint t0 = tris_at + k * 12;
            float t = triangle(blk, t0, o, d, tmin, limit);
            if (t >= 0.0f) {
                limit = t;
                best = blk[t0 + 3];
                if (any) return (uint2)(as_uint(limit), best);
            }
        }
    }
    return (uint2)(as_uint(limit), best);
}

__kernel void closest(__global const uint* blk, __global const uint* rays, __global uint* out, uint n) {
    uint r = get_global_id(0);
    if (r >= n) return;
    uint2 h = traverse(blk, rays, r, false);
    out[r * 2] = h.x;
    out[r * 2 + 1] = h.y;
}

__kernel void occluded(__global const uint* blk, __global const uint* rays, __global uint* out, uint n) {
    uint r = get_global_id(0);
    if (r >= n) return;
    out[r] = traverse(blk, rays, r, true).y != MISS ? 1u : 0u;
}
