/* somgen's mesh kernels: per-triangle geometry, band selection and the conservative top-down rasterisation
 * of the geometry in a height band, each one pass over the triangles with no temporaries.
 *
 * Every value is computed with the same IEEE double operations, in the same order, as the numpy code
 * they replace (somgen.scene.floors.face_geometry, somgen.scene.navigable.obstacle_cells), so results
 * are equal to the bit (tests/test_mesh_native.py); compiled with -ffp-contract=off (no FMA). */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* numpy's minimum / maximum: a NaN operand wins. */
static inline double mn(double a, double b) { return (a < b || a != a) ? a : b; }
static inline double mx(double a, double b) { return (a > b || a != a) ? a : b; }

/* The unit normals' y (up) component (0 where the area is 0: the only component somgen reads, so the other two
 * are not written: at 4.4 M triangles 70 MB less of fresh pages), areas, centroids (3 per face), lowest and
 * highest y. */
void somgen_face_geometry(const double *v, const int64_t *f, size_t nf, double *ny, double *areas,
                          double *centroids, double *ymin, double *ymax) {
    for (size_t i = 0; i < nf; i++) {
        const double *a = v + 3 * f[3 * i], *b = v + 3 * f[3 * i + 1], *c = v + 3 * f[3 * i + 2];
        const double e1x = b[0] - a[0], e1y = b[1] - a[1], e1z = b[2] - a[2];
        const double e2x = c[0] - a[0], e2y = c[1] - a[1], e2z = c[2] - a[2];
        const double cx = e1y * e2z - e1z * e2y, cy = e1z * e2x - e1x * e2z, cz = e1x * e2y - e1y * e2x;
        const double norm = sqrt((cx * cx + cy * cy) + cz * cz);
        double *m = centroids + 3 * i;
        ny[i] = norm > 0 ? cy / norm : 0.0;
        areas[i] = norm / 2.0;
        m[0] = ((a[0] + b[0]) + c[0]) / 3.0;
        m[1] = ((a[1] + b[1]) + c[1]) / 3.0;
        m[2] = ((a[2] + b[2]) + c[2]) / 3.0;
        ymin[i] = mn(mn(a[1], b[1]), c[1]);
        ymax[i] = mx(mx(a[1], b[1]), c[1]);
    }
}

/* Indices of the faces overlapping the open band (lo, hi) in y whose centroid lies in the box
 * [xmin, xmax] x [zmin, zmax]; returns their number (written to out, ascending). */
size_t somgen_band_faces(const double *ymin, const double *ymax, const double *centroids, size_t nf,
                         double lo, double hi, double xmin, double zmin, double xmax, double zmax, int64_t *out) {
    size_t k = 0;
    for (size_t i = 0; i < nf; i++) {
        const double *m = centroids + 3 * i;
        if (ymax[i] > lo && ymin[i] < hi && m[0] >= xmin && m[0] <= xmax && m[2] >= zmin && m[2] <= zmax)
            out[k++] = (int64_t)i;
    }
    return k;
}

typedef struct {
    double ox, oz, res;   /* grid origin (x, z) and cell size */
    int64_t rows, cols;
    double touch;         /* TOUCH_TOL, in cells */
} Grid;

static inline void mark(uint8_t *out, const Grid *g, int64_t r0, int64_t c0, int64_t r1, int64_t c1) {
    for (int64_t r = r0; r <= r1; r++)
        for (int64_t c = c0; c <= c1; c++) out[r * g->cols + c] = 1;
}

/* One triangle (corners t, 3 x 3) whose part in the band spans the valid of the np (3 or 9) floor-plane
 * points pu, pv (cell units): mark every cell its convex hull touches (navigable._rasterise). */
static void rasterise(uint8_t *out, const Grid *g, const double *t, const double *pu, const double *pv,
                      const int *valid, int np) {
    double lu = INFINITY, lv = INFINITY, hu = -INFINITY, hv = -INFINITY;
    int any = 0;
    for (int p = 0; p < np; p++) {
        lu = mn(lu, valid[p] ? pu[p] : INFINITY); lv = mn(lv, valid[p] ? pv[p] : INFINITY);
        hu = mx(hu, valid[p] ? pu[p] : -INFINITY); hv = mx(hv, valid[p] ? pv[p] : -INFINITY);
        any |= valid[p];
    }
    if (!any) return;
    const double c0f = mx(floor(lu - g->touch), 0.0), r0f = mx(floor(lv - g->touch), 0.0);
    const double c1f = mn(floor(hu + g->touch), (double)(g->cols - 1)), r1f = mn(floor(hv + g->touch), (double)(g->rows - 1));
    if (!(c0f <= c1f) || !(r0f <= r1f)) return;
    const int64_t c0 = (int64_t)c0f, r0 = (int64_t)r0f, c1 = (int64_t)c1f, r1 = (int64_t)r1f;
    if (c1 == c0 || r1 == r0) { mark(out, g, r0, c0, r1, c1); return; }
    /* Separating axes: normals of the 3 projected edges and of the band-plane crossings. */
    double tu[3], tv[3], au[4], av[4], pmin[4], pmax[4], rad[4];
    for (int i = 0; i < 3; i++) { tu[i] = (t[3 * i] - g->ox) / g->res; tv[i] = (t[3 * i + 2] - g->oz) / g->res; }
    for (int i = 0; i < 3; i++) {
        const int j = (i + 1) % 3;
        const double eu = tu[j] - tu[i], ev = tv[j] - tv[i];
        au[i] = -ev; av[i] = eu;
    }
    {
        const double e1x = t[3] - t[0], e1y = t[4] - t[1], e1z = t[5] - t[2];
        const double e2x = t[6] - t[0], e2y = t[7] - t[1], e2z = t[8] - t[2];
        au[3] = e1y * e2z - e1z * e2y;
        av[3] = e1x * e2y - e1y * e2x;
    }
    for (int a = 0; a < 4; a++) {
        double lo = INFINITY, hi = -INFINITY;
        for (int p = 0; p < np; p++) {
            const double d = pu[p] * au[a] + pv[p] * av[a];
            lo = mn(lo, valid[p] ? d : INFINITY);
            hi = mx(hi, valid[p] ? d : -INFINITY);
        }
        pmin[a] = lo; pmax[a] = hi;
        rad[a] = 0.5 * (fabs(au[a]) + fabs(av[a])) + g->touch * sqrt(au[a] * au[a] + av[a] * av[a]);
    }
    for (int64_t r = r0; r <= r1; r++) {
        const double cv = (double)r + 0.5;
        for (int64_t c = c0; c <= c1; c++) {
            const double cu = (double)c + 0.5;
            int hit = 1;
            for (int a = 0; a < 4 && hit; a++) {
                const double d = cu * au[a] + cv * av[a];
                hit = pmax[a] >= d - rad[a] && pmin[a] <= d + rad[a];
            }
            if (hit) out[r * g->cols + c] = 1;
        }
    }
}

/* out (rows x cols, row-major uint8): cells touched by the floor-plane projection of the geometry inside
 * lo < y < hi (navigable.obstacle_cells): triangles reaching more than height_tol into the band, over
 * the grid's extent, clipped to [lo, hi] (those wholly inside keep their corners). */
void somgen_obstacle_cells(const double *v, const int64_t *f, const double *ymin, const double *ymax, size_t nf,
                           double lo, double hi, double height_tol, double ox, double oz, double res,
                           int64_t rows, int64_t cols, double touch, uint8_t *out) {
    const Grid g = {ox, oz, res, rows, cols, touch};
    const double gx1 = ox + (double)cols * res, gz1 = oz + (double)rows * res;
    for (size_t i = 0; i < nf; i++) {
        if (!(ymax[i] > lo + height_tol && ymin[i] < hi - height_tol)) continue;
        double t[9];
        for (int k = 0; k < 3; k++) {
            const double *p = v + 3 * f[3 * i + k];
            t[3 * k] = p[0]; t[3 * k + 1] = p[1]; t[3 * k + 2] = p[2];
        }
        if (!(mx(mx(t[0], t[3]), t[6]) >= ox && mn(mn(t[0], t[3]), t[6]) <= gx1
              && mx(mx(t[2], t[5]), t[8]) >= oz && mn(mn(t[2], t[5]), t[8]) <= gz1)) continue;
        double px[9], pz[9], pu[9], pv[9];
        int valid[9];
        const int inside = ymin[i] >= lo && ymax[i] <= hi;   /* wholly in the band: its 3 corners */
        const int np = inside ? 3 : 9;
        for (int k = 0; k < 3; k++) {
            px[k] = t[3 * k]; pz[k] = t[3 * k + 2];
            valid[k] = inside || (t[3 * k + 1] >= lo && t[3 * k + 1] <= hi);
        }
        for (int q = 0; q < 2 && !inside; q++) {   /* crossings of the planes y = lo and y = hi, edge k -> k+1 */
            const double cy = q ? hi : lo;
            for (int k = 0; k < 3; k++) {
                const double *a = t + 3 * k, *b = t + 3 * ((k + 1) % 3);
                const double s = (cy - a[1]) / (b[1] - a[1]);
                const int ok = a[1] != b[1] && s >= 0 && s <= 1;
                const double s0 = ok ? s : 0.0;
                px[3 + 3 * q + k] = a[0] + s0 * (b[0] - a[0]);
                pz[3 + 3 * q + k] = a[2] + s0 * (b[2] - a[2]);
                valid[3 + 3 * q + k] = ok;
            }
        }
        for (int p = 0; p < np; p++) { pu[p] = (px[p] - ox) / res; pv[p] = (pz[p] - oz) / res; }
        rasterise(out, &g, t, pu, pv, valid, np);
    }
}

/* The instance layer's hull points (somgen.som.instances): faces sel[0..n) sorted by instance, the group
 * of instance g being sel[starts[g] .. starts[g + 1]) (starts[groups] = n). Each group's distinct corner
 * vertices (in first-seen order) go to out (x, y int32 pairs: rint(((coordinate - origin) / res - 0.5) *
 * scale), as numpy computes them), group g's from vstarts[g]; vstarts[groups] is the total. stamp: nv
 * int64 scratch, all -1 on entry. */
void somgen_instance_points(const double *v, const int64_t *f, const int64_t *sel, const int64_t *starts,
                            size_t groups, double ox, double oz, double res, double scale, int64_t *stamp,
                            int32_t *out, int64_t *vstarts) {
    int64_t k = 0;
    for (size_t g = 0; g < groups; g++) {
        vstarts[g] = k;
        for (int64_t j = starts[g]; j < starts[g + 1]; j++) {
            const int64_t *tri = f + 3 * sel[j];
            for (int c = 0; c < 3; c++) {
                const int64_t id = tri[c];
                if (stamp[id] == (int64_t)g) continue;
                stamp[id] = (int64_t)g;
                const double *p = v + 3 * id;
                out[2 * k] = (int32_t)rint(((p[0] - ox) / res - 0.5) * scale);
                out[2 * k + 1] = (int32_t)rint(((p[2] - oz) / res - 0.5) * scale);
                k++;
            }
        }
    }
    vstarts[groups] = k;
}
