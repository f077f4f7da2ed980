/* somgen's fused vote (capture/vote.py has the rules and the numpy reference it equals to the count).
 *
 * One pass over the rays of each view: band test (two comparisons of the depth against the ray's band
 * bounds), cell of the point, first touch of a cell in this view (a per-cell stamp, so a cell is listed
 * once per view whatever the ray order), and for points above the obstacle height a (cell slot, class)
 * record. After the view: per slot the most frequent class (ties: lowest class index) from a per-slot
 * class count scratch that is reset record by record, then one n_obs count per touched cell and one class
 * vote per touched cell that had an obstacle point. No float temporaries leave registers; every float
 * operation is the one numpy does in float32 (compiled with -ffp-contract=off: no FMA), so the cells
 * are the same to the bit. Counts are integer additions (atomic when several threads share the arrays):
 * they commute, so the result does not depend on how views are split over threads.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Per ray of a period: band bounds lo, hi; cell steps drow, dcol; vertical direction dy. */
enum { LO, HI, DROW, DCOL, DY, NCONST };

static inline int64_t read_int(const void *a, int kind, size_t i) {
    switch (kind) {
    case 1: return ((const int8_t *)a)[i];
    case 2: return ((const int16_t *)a)[i];
    case -4: return ((const uint32_t *)a)[i];
    case 4: return ((const int32_t *)a)[i];
    default: return ((const int64_t *)a)[i];
    }
}

static inline void count(void *a, int size, int atomic, size_t i) {
    if (size == 2) {
        uint16_t *p = (uint16_t *)a + i;
        if (atomic) __atomic_fetch_add(p, 1, __ATOMIC_RELAXED); else *p += 1;
    } else {
        uint32_t *p = (uint32_t *)a + i;
        if (atomic) __atomic_fetch_add(p, 1, __ATOMIC_RELAXED); else *p += 1;
    }
}

/* Vote nviews views of p rays each. depth: (nviews * p) floats; labels: the class of each ray, or with a
 * lookup (lookup_kind != 0) an index into lookup (numpy rules: negative indices count from the end).
 * consts: (period, NCONST) floats, ray r of view v uses row (first + v * p + r) % period (p divides
 * period; first: the rays before this share of the batch). view: (nviews, 3)
 * floats: the view's continuous row and column of its origin and its camera height above the floor.
 * Returns the number of points in the band, -1 for a label outside the lookup, -2 for a class outside
 * [0, classes). */
int64_t somgen_vote(size_t nviews, size_t p, size_t period, size_t first, const float *depth, const void *labels,
                    int label_kind, const void *lookup, int64_t lookup_len, int lookup_kind,
                    const float *consts, const float *view, int32_t rows, int32_t cols, int32_t classes,
                    float h_obstacle, void *n_obs, void *votes, int count_size, int atomic,
                    uint32_t *mark, uint32_t *token, int32_t *cell_of, uint32_t *best, int32_t *records,
                    uint32_t *counts, size_t cells) {
    /* Scratch, owned by the caller and reused across calls: mark (2 * cells: stamp of the view that last
     * touched the cell, its slot in that view), token (the last stamp used), cell_of (slot -> cell),
     * best (2 per slot: count and class), records (2 per pixel: slot and class of an obstacle point),
     * counts (slots * classes, all zero between views). */
    const float frows = (float)rows, fcols = (float)cols;
    int64_t band = 0;
    for (size_t v = 0; v < nviews; v++) {
        uint32_t tok = ++*token;
        if (tok == 0) { /* wrapped after 2^32 views: forget every stamp */
            for (size_t c = 0; c < cells; c++) mark[2 * c] = 0;
            tok = ++*token;
        }
        const float r0 = view[3 * v], c0 = view[3 * v + 1], ch = view[3 * v + 2];
        const float *d = depth + v * p;
        const float *k = consts + NCONST * ((first + v * p) % period);
        size_t base = v * p;
        int32_t slots = 0, nrec = 0, last_cell = -1, last_slot = -1;
        for (size_t i = 0; i < p; i++, k += NCONST) {
            const float di = d[i];
            if (!(di >= k[LO] && di <= k[HI])) continue;
            band++;
            const float row = r0 + di * k[DROW], col = c0 + di * k[DCOL];
            if (!(row >= 0.0f && row < frows && col >= 0.0f && col < fcols)) continue;
            const int32_t cell = (int32_t)row * cols + (int32_t)col;
            int32_t slot = last_slot;
            if (cell != last_cell) {
                uint32_t *m = mark + 2 * (size_t)cell;
                if (m[0] != tok) {
                    m[0] = tok;
                    m[1] = (uint32_t)slots;
                    cell_of[slots] = cell;
                    best[2 * slots] = 0;
                    best[2 * slots + 1] = 0;
                    slots++;
                }
                slot = (int32_t)m[1];
                last_cell = cell;
                last_slot = slot;
            }
            const float h = ch + di * k[DY];
            if (h > h_obstacle) {
                int64_t c = read_int(labels, label_kind, base + i);
                if (lookup_kind) {
                    if (c < 0) c += lookup_len;
                    if (c < 0 || c >= lookup_len) return -1;
                    c = read_int(lookup, lookup_kind, (size_t)c);
                }
                if (c < 0 || c >= classes) return -2;
                records[2 * nrec] = slot;
                records[2 * nrec + 1] = (int32_t)c;
                nrec++;
            }
        }
        for (int32_t j = 0; j < nrec; j++) { /* running majority: ties go to the lowest class */
            const int32_t s = records[2 * j], c = records[2 * j + 1];
            const uint32_t n = ++counts[(size_t)s * classes + c];
            uint32_t *b = best + 2 * s;
            if (n > b[0] || (n == b[0] && (uint32_t)c < b[1])) { b[0] = n; b[1] = (uint32_t)c; }
        }
        for (int32_t j = 0; j < nrec; j++) counts[(size_t)records[2 * j] * classes + records[2 * j + 1]] = 0;
        for (int32_t s = 0; s < slots; s++) {
            const size_t cell = (size_t)cell_of[s];
            count(n_obs, count_size, atomic, cell);
            if (best[2 * s]) count(votes, count_size, atomic, cell * (size_t)classes + best[2 * s + 1]);
        }
    }
    return band;
}
