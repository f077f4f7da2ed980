/* somgen's packet kernel: rtcIntersect16 over coherent camera rays, against the Embree 4 that the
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
extern void rtcIntersect16(const int *valid, RTCScene scene, void *rayhit, void *args);

#define INVALID 0xFFFFFFFFu

typedef struct __attribute__((aligned(64))) {
    float org_x[16], org_y[16], org_z[16], tnear[16];
    float dir_x[16], dir_y[16], dir_z[16], time[16];
    float tfar[16];
    unsigned int mask[16], id[16], flags[16];
    float Ng_x[16], Ng_y[16], Ng_z[16], u[16], v[16];
    unsigned int primID[16], geomID[16];
    unsigned int inst[8][16]; /* instID / instPrimID, room for any instance level count */
} RayHit16;

typedef struct {
    int flags;        /* RTCRayQueryFlags: 1 = coherent */
    int feature_mask; /* RTCFeatureFlags: all */
    void *context, *filter, *intersect;
    float min_width;
    char pad[64];
} IntersectArgs;

RTCDevice somgen_device(void) { return rtcNewDevice(NULL); }
int somgen_error(RTCDevice device) { return rtcGetDeviceError(device); }
void somgen_release(RTCDevice device, RTCScene scene) {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
}

/* A committed scene of one triangle geometry (vertices and faces are copied into Embree's buffers). */
RTCScene somgen_scene(RTCDevice device, const float *vertices, size_t nv, const unsigned int *faces, size_t nf,
                      int quality) {
    RTCScene scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(scene, quality);
    RTCGeometry geom = rtcNewGeometry(device, 0 /* triangle */);
    float *vb = rtcSetNewGeometryBuffer(geom, 1 /* vertex */, 0, 0x9003 /* float3 */, 12, nv);
    unsigned int *ib = rtcSetNewGeometryBuffer(geom, 0 /* index */, 0, 0x5003 /* uint3 */, 12, nf);
    if (!vb || !ib) return NULL;
    memcpy(vb, vertices, 12 * nv);
    memcpy(ib, faces, 12 * nf);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    return scene;
}

/* First hit of n rays (origin, direction as 6 floats each) within [0, tfar] (tfar NULL: unbounded).
 * t_out: ray parameter, inf on a miss; prim_out: triangle id, 0xFFFFFFFF on a miss. A ray whose tfar
 * is negative is not traced (a miss). */
void somgen_cast(RTCScene scene, const float *rays, const float *tfar, size_t n, float *t_out,
                 unsigned int *prim_out, int coherent) {
    RayHit16 rh;
    int valid[16];
    IntersectArgs args;
    memset(&args, 0, sizeof(args));
    args.flags = coherent ? 1 : 0;
    args.feature_mask = -1;
    for (size_t s = 0; s < n; s += 16) {
        size_t m = n - s < 16 ? n - s : 16;
        int any = 0;
        for (size_t i = 0; i < 16; i++) {
            float far = INFINITY;
            if (i < m && tfar) far = tfar[s + i];
            valid[i] = (i < m && far >= 0.0f) ? -1 : 0;
            any |= valid[i];
            const float *r = rays + 6 * (s + (i < m ? i : 0));
            rh.org_x[i] = r[0]; rh.org_y[i] = r[1]; rh.org_z[i] = r[2];
            rh.dir_x[i] = r[3]; rh.dir_y[i] = r[4]; rh.dir_z[i] = r[5];
            rh.tnear[i] = 0.0f; rh.time[i] = 0.0f; rh.tfar[i] = far;
            rh.mask[i] = INVALID; rh.id[i] = 0; rh.flags[i] = 0;
            rh.geomID[i] = INVALID; rh.primID[i] = INVALID;
        }
        if (any) rtcIntersect16(valid, scene, &rh, &args);
        for (size_t i = 0; i < m; i++) {
            int hit = rh.geomID[i] != INVALID;
            t_out[s + i] = hit ? rh.tfar[i] : INFINITY;
            prim_out[s + i] = hit ? rh.primID[i] : INVALID;
        }
    }
}
