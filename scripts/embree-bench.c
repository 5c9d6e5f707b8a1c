/* Embree's closest-hit and any-hit rates on the rays `kairos bench trace --dump FILE` wrote,
 * on one thread, for comparison with kairos's CPU kernel on the same core and the same rays.
 * Both APIs are timed: one ray a call (rtcIntersect1, rtcOccluded1) and streams of 4096
 * rays flagged incoherent (rtcIntersect1M, rtcOccluded1M), as kairos's jobs hand their
 * queues to its kernel. Build and run through scripts/embree-bench.sh. The dump is little-endian: "KRTRACE1",
 * u32 triangles, u32 rays, triangles x 9 f32 (corners), rays x 6 f32 (origin, direction). */
#include <embree3/rtcore.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s DUMP\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    char magic[8];
    uint32_t nt, nr;
    if (!f || fread(magic, 1, 8, f) != 8 || memcmp(magic, "KRTRACE1", 8) || fread(&nt, 4, 1, f) != 1 || fread(&nr, 4, 1, f) != 1) {
        fprintf(stderr, "%s: not a kairos trace dump\n", argv[1]);
        return 1;
    }
    float *tri = malloc((size_t)nt * 36), *ray = malloc((size_t)nr * 24);
    if (fread(tri, 36, nt, f) != nt || fread(ray, 24, nr, f) != nr) {
        fprintf(stderr, "%s: truncated\n", argv[1]);
        return 1;
    }
    fclose(f);
    RTCDevice dev = rtcNewDevice("threads=1");
    double t0 = now();
    RTCScene scene = rtcNewScene(dev);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, (size_t)nt * 3);
    uint32_t *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, nt);
    memcpy(v, tri, (size_t)nt * 36);
    for (uint32_t i = 0; i < nt * 3; i++) ix[i] = i;
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(scene);
    double build = now() - t0;

    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    uint32_t hits = 0;
    t0 = now();
    for (uint32_t i = 0; i < nr; i++) {
        const float *r = ray + 6 * (size_t)i;
        struct RTCRayHit rh;
        rh.ray.org_x = r[0]; rh.ray.org_y = r[1]; rh.ray.org_z = r[2];
        rh.ray.dir_x = r[3]; rh.ray.dir_y = r[4]; rh.ray.dir_z = r[5];
        rh.ray.tnear = 0.0f; rh.ray.tfar = INFINITY; rh.ray.mask = 0xFFFFFFFF; rh.ray.flags = 0; rh.ray.time = 0.0f;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(scene, &ctx, &rh);
        hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
    }
    double closest = now() - t0;
    t0 = now();
    for (uint32_t i = 0; i < nr; i++) {
        const float *r = ray + 6 * (size_t)i;
        struct RTCRay ry;
        ry.org_x = r[0]; ry.org_y = r[1]; ry.org_z = r[2];
        ry.dir_x = r[3]; ry.dir_y = r[4]; ry.dir_z = r[5];
        ry.tnear = 0.0f; ry.tfar = INFINITY; ry.mask = 0xFFFFFFFF; ry.flags = 0; ry.time = 0.0f;
        rtcOccluded1(scene, &ctx, &ry);
    }
    double any = now() - t0;

    enum { STREAM = 4096 };
    struct RTCRayHit *rhs = malloc(sizeof(struct RTCRayHit) * STREAM);
    struct RTCRay *rys = malloc(sizeof(struct RTCRay) * STREAM);
    struct RTCIntersectContext sctx;
    rtcInitIntersectContext(&sctx);
    sctx.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    uint32_t stream_hits = 0;
    t0 = now();
    for (uint32_t s = 0; s < nr; s += STREAM) {
        uint32_t n = nr - s < STREAM ? nr - s : STREAM;
        for (uint32_t k = 0; k < n; k++) {
            const float *r = ray + 6 * (size_t)(s + k);
            struct RTCRayHit *rh = rhs + k;
            rh->ray.org_x = r[0]; rh->ray.org_y = r[1]; rh->ray.org_z = r[2];
            rh->ray.dir_x = r[3]; rh->ray.dir_y = r[4]; rh->ray.dir_z = r[5];
            rh->ray.tnear = 0.0f; rh->ray.tfar = INFINITY; rh->ray.mask = 0xFFFFFFFF; rh->ray.flags = 0; rh->ray.time = 0.0f;
            rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect1M(scene, &sctx, rhs, n, sizeof(struct RTCRayHit));
        for (uint32_t k = 0; k < n; k++) stream_hits += rhs[k].hit.geomID != RTC_INVALID_GEOMETRY_ID;
    }
    double closest_stream = now() - t0;
    t0 = now();
    for (uint32_t s = 0; s < nr; s += STREAM) {
        uint32_t n = nr - s < STREAM ? nr - s : STREAM;
        for (uint32_t k = 0; k < n; k++) {
            const float *r = ray + 6 * (size_t)(s + k);
            struct RTCRay *ry = rys + k;
            ry->org_x = r[0]; ry->org_y = r[1]; ry->org_z = r[2];
            ry->dir_x = r[3]; ry->dir_y = r[4]; ry->dir_z = r[5];
            ry->tnear = 0.0f; ry->tfar = INFINITY; ry->mask = 0xFFFFFFFF; ry->flags = 0; ry->time = 0.0f;
        }
        rtcOccluded1M(scene, &sctx, rys, n, sizeof(struct RTCRay));
    }
    double any_stream = now() - t0;
    if (stream_hits != hits) {
        fprintf(stderr, "rtcIntersect1M hit %u rays, rtcIntersect1 %u\n", stream_hits, hits);
        return 1;
    }
    printf("{\"triangles\": %u, \"rays\": %u, \"build_s\": %.4f, \"closest_rays_per_s\": %.1f, \"any_rays_per_s\": %.1f, "
           "\"closest_stream_rays_per_s\": %.1f, \"any_stream_rays_per_s\": %.1f, \"hit_fraction\": %.6f, \"embree\": \"%d.%d.%d\"}\n",
           nt, nr, build, nr / closest, nr / any, nr / closest_stream, nr / any_stream, (double)hits / nr, RTC_VERSION_MAJOR, RTC_VERSION_MINOR, RTC_VERSION_PATCH);
    free(rhs);
    free(rys);
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return 0;
}
