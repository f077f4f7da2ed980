/* somgen's packet kernel: rtcIntersect8 (or 16) over coherent camera rays, against the Embree 4 that the
 * embreex wheel ships. Only the few Embree declarations it needs are written out here (no headers
 * ship in the wheel); the layouts are Embree 4's RTCRayHit16 and RTCIntersectArguments. */
#include <math.h>
#include <stddef.h>
#include <string.h>

typedef void *RTCDevice;
typedef void *RTCScene;
typedef void *RTCGeometry;

extern RTCDevice rtcNewDevice(const char *config);
extern void rtcReleaseDevice(RTCDevice device);
extern int rtcGetDeviceError(RTCDevice device);
extern RTCScene rtcNewScene(RTCDevice device);
extern void rtcReleaseScene(RTCScene scene);
extern void rtcSetSceneBuildQuality(RTCScene scene, int quality);
extern RTCGeometry rtcNewGeometry(RTCDevice device, int type);
extern void *rtcSetNewGeometryBuffer(RTCGeometry geometry, int type, unsigned int slot, int format,
                                     size_t byteStride, size_t itemCount);
extern void rtcCommitGeometry(RTCGeometry geometry);
extern unsigned int rtcAttachGeometry(RTCScene scene, RTCGeometry geometry);
extern void rtcReleaseGeometry(RTCGeometry geometry);
extern void rtcCommitScene(RTCScene scene);

#define INVALID 0xFFFFFFFFu
/* RTC_RAY_QUERY_FLAG_COHERENT of Embree 4's rtcore_common.h: packet traversal shared by the rays of a
 * packet (1.6-2 x faster on camera rays than the incoherent default). */
#define COHERENT (1 << 16)
/* Rays per packet: 8 (rtcIntersect8, one AVX2 packet) or 16 (rtcIntersect16). */
#ifndef PACKET
#define PACKET 8
#endif
#if PACKET == 8
#define INTERSECT rtcIntersect8
#else
#define INTERSECT rtcIntersect16
#endif
extern void INTERSECT(const int *valid, RTCScene scene, void *rayhit, void *args);

typedef struct __attribute__((aligned(64))) {
    float org_x[PACKET], org_y[PACKET], org_z[PACKET], tnear[PACKET];
    float dir_x[PACKET], dir_y[PACKET], dir_z[PACKET], time[PACKET];
    float tfar[PACKET];
    unsigned int mask[PACKET], id[PACKET], flags[PACKET];
    float Ng_x[PACKET], Ng_y[PACKET], Ng_z[PACKET], u[PACKET], v[PACKET];
    unsigned int primID[PACKET], geomID[PACKET];
    unsigned int inst[8][PACKET]; /* instID / instPrimID, room for any instance level count */
} RayHitN;

typedef struct {
    int flags;        /* RTCRayQueryFlags: COHERENT (Embree 4's bit 16; Embree 3's context flag was bit 0) */
    int feature_mask; /* RTCFeatureFlags: all */
    void *context, *filter, *intersect;
    float min_width;
    char pad[64];
} IntersectArgs;

/* Embree picks its widest ISA by default, and its AVX-512 BVH and intersectors break ties between triangles
 * otherwise than its AVX2 ones (another hit on a few rays in 10^4), so the same scene's SOM would depend on
 * the CPU. AVX2 at most: the same hits on every x86-64 CPU since 2013 (an older one has its own).
 * -DSOMGEN_NATIVE_ISA (the opt-in embree-native engine) leaves the choice to Embree: faster on AVX-512. */
#ifdef SOMGEN_NATIVE_ISA
const char *const SOMGEN_DEVICE_CONFIG = "";
#else
const char *const SOMGEN_DEVICE_CONFIG = "max_isa=avx2";
#endif
RTCDevice somgen_device(void) { return rtcNewDevice(SOMGEN_DEVICE_CONFIG); }
int somgen_error(RTCDevice device) { return rtcGetDeviceError(device); }
void somgen_release(RTCDevice device, RTCScene scene) {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
}

/* A committed scene of one triangle geometry: vertices (nv x 3) and faces (nf x 3) written into Embree's
 * buffers, converted there from double / int64 (wide != 0) or copied from float / uint32, so that a mesh's
 * float64 arrays need no float32 copy in between. (float)x rounds to nearest as numpy's astype does, and
 * an index is taken modulo 2^32 as astype(uint32) takes it: the same buffers either way. */
RTCScene somgen_scene(RTCDevice device, const void *vertices, size_t nv, const void *faces, size_t nf, int quality,
                      int wide) {
    RTCScene scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(scene, quality);
    RTCGeometry geom = rtcNewGeometry(device, 0 /* triangle */);
    float *vb = rtcSetNewGeometryBuffer(geom, 1 /* vertex */, 0, 0x9003 /* float3 */, 12, nv);
    unsigned int *ib = rtcSetNewGeometryBuffer(geom, 0 /* index */, 0, 0x5003 /* uint3 */, 12, nf);
    if (!vb || !ib) return NULL;
    if (wide) {
        const double *v = vertices;
        const long long *f = faces;
        for (size_t i = 0; i < 3 * nv; i++) vb[i] = (float)v[i];
        for (size_t i = 0; i < 3 * nf; i++) ib[i] = (unsigned int)f[i];
    } else {
        memcpy(vb, vertices, 12 * nv);
        memcpy(ib, faces, 12 * nf);
    }
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    return scene;
}

static void init_args(IntersectArgs *args, int coherent) {
    memset(args, 0, sizeof(*args));
    args->flags = coherent ? COHERENT : 0;
    args->feature_mask = -1;
}

/* The constant fields of a packet (set once: Embree writes only tfar, Ng, u, v, primID, geomID). */
static void init_packet(RayHitN *rh) {
    for (int i = 0; i < PACKET; i++) {
        rh->tnear[i] = 0.0f; rh->time[i] = 0.0f;
        rh->mask[i] = INVALID; rh->id[i] = 0; rh->flags[i] = 0;
    }
}

/* Trace one filled packet of m rays (tfar set, negative: not traced) and write its hits. */
static void trace(RTCScene scene, RayHitN *rh, size_t m, IntersectArgs *args, float *t_out,
                  unsigned int *prim_out) {
    int valid[PACKET] __attribute__((aligned(64))), any = 0;
    for (int i = 0; i < PACKET; i++) {
        valid[i] = ((size_t)i < m && rh->tfar[i] >= 0.0f) ? -1 : 0;
        any |= valid[i];
        rh->geomID[i] = INVALID;
        rh->primID[i] = INVALID;
    }
    if (any) INTERSECT(valid, scene, rh, args);
    for (size_t i = 0; i < m; i++) {
        const int hit = rh->geomID[i] != INVALID;
        t_out[i] = hit ? rh->tfar[i] : INFINITY;
        prim_out[i] = hit ? rh->primID[i] : INVALID;
    }
}

/* First hit of n rays (origin, direction as 6 floats each) within [0, tfar] (tfar NULL: unbounded).
 * t_out: ray parameter, inf on a miss; prim_out: triangle id, 0xFFFFFFFF on a miss. A ray whose tfar
 * is negative is not traced (a miss). */
void somgen_cast(RTCScene scene, const float *rays, const float *tfar, size_t n, float *t_out,
                 unsigned int *prim_out, int coherent) {
    RayHitN rh;
    IntersectArgs args;
    init_args(&args, coherent);
    init_packet(&rh);
    for (size_t s = 0; s < n; s += PACKET) {
        const size_t m = n - s < PACKET ? n - s : PACKET;
        for (size_t i = 0; i < PACKET; i++) {
            const size_t k = s + (i < m ? i : 0);
            const float *r = rays + 6 * k;
            rh.org_x[i] = r[0]; rh.org_y[i] = r[1]; rh.org_z[i] = r[2];
            rh.dir_x[i] = r[3]; rh.dir_y[i] = r[4]; rh.dir_z[i] = r[5];
            rh.tfar[i] = tfar ? tfar[k] : INFINITY;
        }
        trace(scene, &rh, m, &args, t_out + s, prim_out + s);
    }
}

/* The rays of nviews camera views, made here: view v's origin (origins[3 v ..]) and the directions of
 * its pixels, dirs: 3 rows (x, y, z) of period floats, ray r of view v taking column (first + v p + r)
 * % period (a block's cycle of headings), packed in pixel order (4 x 4 tiles measured no faster).
 * tfar, t_out, prim_out: per ray of these views, as in somgen_cast. */
void somgen_cast_views(RTCScene scene, size_t nviews, size_t p, size_t period, size_t first, const float *origins,
                       const float *dirs, const float *tfar, float *t_out, unsigned int *prim_out, int coherent) {
    RayHitN rh;
    IntersectArgs args;
    init_args(&args, coherent);
    init_packet(&rh);
    for (size_t v = 0; v < nviews; v++) {
        const float ox = origins[3 * v], oy = origins[3 * v + 1], oz = origins[3 * v + 2];
        const size_t base = v * p, col = (first + base) % period;
        const float *dx = dirs + col, *dy = dirs + period + col, *dz = dirs + 2 * period + col;
        for (int i = 0; i < PACKET; i++) { rh.org_x[i] = ox; rh.org_y[i] = oy; rh.org_z[i] = oz; }
        for (size_t s = 0; s < p; s += PACKET) {
            const size_t m = p - s < PACKET ? p - s : PACKET;
            for (size_t i = 0; i < PACKET; i++) {
                const size_t r = s + (i < m ? i : 0);
                rh.dir_x[i] = dx[r]; rh.dir_y[i] = dy[r]; rh.dir_z[i] = dz[r];
                rh.tfar[i] = tfar ? tfar[base + r] : INFINITY;
            }
            trace(scene, &rh, m, &args, t_out + base + s, prim_out + base + s);
        }
    }
}
