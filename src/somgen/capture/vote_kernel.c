/* somgen's fused vote (capture/vote.py has the rules and the numpy reference it equals to the count).
 *
 * Two passes over the rays of each view: band test (two comparisons of the depth against the ray's band
 * bounds) and cell of the point; then first touch of a cell in this view (a per-cell stamp, so a cell is
 * listed once per view whatever the ray order), and for points above the obstacle height a (cell slot,
 * class) record. With AVX2 and build-som's labels (triangle ids and a class lookup) the second pass walks
 * runs of rays with the same code and triangle, found 8 rays at a time, and counts each run once with its
 * length (on bench_vote.py's floor a run is 4.9 rays, one of the same code 11.7: its `runs`). After the view: per slot the most frequent class (ties: lowest class index) from a per-slot
 * class count scratch that is reset record by record, then one n_obs count per touched cell and one class
 * vote per touched cell that had an obstacle point. No float temporaries leave registers; every float
 * operation is the one numpy does in float32 (compiled with -ffp-contract=off: no FMA), so the cells
 * are the same to the bit. Counts are integer additions (atomic when several threads share the arrays):
 * they commute, so the result does not depend on how views are split over threads.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Fields of a slot (a cell touched by the current view): its cell, the best class count so far and
 * that class, its first class and that class's count. */
enum { S_CELL, S_BEST_N, S_BEST_C, S_C1, S_N1, S_SIZE };

/* Rows of the per-ray constants: band bounds lo, hi; cell steps drow, dcol; vertical direction dy. */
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

/* Pass 1 of a view, without branches: per ray its code, cell * 2 + (point above the obstacle height), or
 * -1 for a point outside the band or the window. Depths outside the band are zeroed before they reach
 * the cell (no inf into the integer conversion). SSE2 (every x86-64) does 4 rays at a time with the
 * same IEEE float32 operations as the scalar loop, which does the rest and every other machine
 * (-DSOMGEN_NO_AVX2 / -DSOMGEN_SCALAR leave the wider paths out: the tests compare all three). */
#if defined(__SSE2__) && !defined(SOMGEN_SCALAR)
#include <emmintrin.h>
static inline __m128i mullo(__m128i a, __m128i b) { /* 32-bit a * b (SSE2 has only the 64-bit product) */
    const __m128i even = _mm_mul_epu32(a, b), odd = _mm_mul_epu32(_mm_srli_si128(a, 4), _mm_srli_si128(b, 4));
    return _mm_unpacklo_epi32(_mm_shuffle_epi32(even, _MM_SHUFFLE(0, 0, 2, 0)),
                              _mm_shuffle_epi32(odd, _MM_SHUFFLE(0, 0, 2, 0)));
}
#endif

#if defined(__x86_64__) && defined(__GNUC__) && !defined(SOMGEN_SCALAR) && !defined(SOMGEN_NO_AVX2)
#include <immintrin.h>
#define SOMGEN_AVX2 1
/* The same as codes() 8 rays at a time, for CPUs with AVX2 (chosen at run time: the portable build
 * runs anywhere). Separate multiply and add (no FMA): the same float32 results. */
__attribute__((target("avx2"))) static int64_t codes_avx2(
    size_t p, const float *restrict d, const float *restrict lo, const float *restrict hi,
    const float *restrict drow, const float *restrict dcol, const float *restrict dy, float r0, float c0, float ch,
    float frows, float fcols, int32_t cols, float h_obstacle, int32_t *restrict code, size_t *done) {
    int64_t band = 0;
    size_t i = 0;
    const __m256 vr0 = _mm256_set1_ps(r0), vc0 = _mm256_set1_ps(c0), vch = _mm256_set1_ps(ch);
    const __m256 zero = _mm256_setzero_ps(), vrows = _mm256_set1_ps(frows), vcols = _mm256_set1_ps(fcols);
    const __m256 vhob = _mm256_set1_ps(h_obstacle);
    const __m256i icols = _mm256_set1_epi32(cols), ones = _mm256_set1_epi32(-1);
    for (; i + 8 <= p; i += 8) {
        const __m256 di = _mm256_loadu_ps(d + i);
        const __m256 in_band = _mm256_and_ps(_mm256_cmp_ps(di, _mm256_loadu_ps(lo + i), _CMP_GE_OQ),
                                             _mm256_cmp_ps(di, _mm256_loadu_ps(hi + i), _CMP_LE_OQ));
        band += __builtin_popcount((unsigned)_mm256_movemask_ps(in_band));
        const __m256 dd = _mm256_and_ps(in_band, di);
        const __m256 row = _mm256_add_ps(vr0, _mm256_mul_ps(dd, _mm256_loadu_ps(drow + i)));
        const __m256 col = _mm256_add_ps(vc0, _mm256_mul_ps(dd, _mm256_loadu_ps(dcol + i)));
        const __m256 h = _mm256_add_ps(vch, _mm256_mul_ps(dd, _mm256_loadu_ps(dy + i)));
        __m256 ok = _mm256_and_ps(in_band, _mm256_and_ps(_mm256_cmp_ps(row, zero, _CMP_GE_OQ),
                                                         _mm256_cmp_ps(row, vrows, _CMP_LT_OQ)));
        ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(col, zero, _CMP_GE_OQ), _mm256_cmp_ps(col, vcols, _CMP_LT_OQ)));
        const __m256i cell = _mm256_add_epi32(_mm256_mullo_epi32(_mm256_cvttps_epi32(_mm256_and_ps(ok, row)), icols),
                                              _mm256_cvttps_epi32(_mm256_and_ps(ok, col)));
        const __m256i ob = _mm256_srli_epi32(_mm256_castps_si256(_mm256_cmp_ps(h, vhob, _CMP_GT_OQ)), 31);
        const __m256i val = _mm256_add_epi32(_mm256_add_epi32(cell, cell), ob), m = _mm256_castps_si256(ok);
        _mm256_storeu_si256((__m256i *)(code + i), _mm256_or_si256(_mm256_and_si256(m, val), _mm256_andnot_si256(m, ones)));
    }
    *done = i;
    return band;
}
#endif

static int64_t codes(size_t p, const float *restrict d, const float *restrict lo, const float *restrict hi,
                     const float *restrict drow, const float *restrict dcol, const float *restrict dy, float r0,
                     float c0, float ch, float frows, float fcols, int32_t cols, float h_obstacle,
                     int32_t *restrict code) {
    int64_t band = 0;
    size_t i = 0;
#ifdef SOMGEN_AVX2
    if (__builtin_cpu_supports("avx2")) band = codes_avx2(p, d, lo, hi, drow, dcol, dy, r0, c0, ch, frows, fcols, cols, h_obstacle, code, &i);
#endif
#if defined(__SSE2__) && !defined(SOMGEN_SCALAR)
    const __m128 vr0 = _mm_set1_ps(r0), vc0 = _mm_set1_ps(c0), vch = _mm_set1_ps(ch), zero = _mm_setzero_ps();
    const __m128 vrows = _mm_set1_ps(frows), vcols = _mm_set1_ps(fcols), vhob = _mm_set1_ps(h_obstacle);
    const __m128i icols = _mm_set1_epi32(cols), ones = _mm_set1_epi32(-1);
    for (; i + 4 <= p; i += 4) {
        const __m128 di = _mm_loadu_ps(d + i);
        const __m128 in_band = _mm_and_ps(_mm_cmpge_ps(di, _mm_loadu_ps(lo + i)), _mm_cmple_ps(di, _mm_loadu_ps(hi + i)));
        band += __builtin_popcount((unsigned)_mm_movemask_ps(in_band));
        const __m128 dd = _mm_and_ps(in_band, di);
        const __m128 row = _mm_add_ps(vr0, _mm_mul_ps(dd, _mm_loadu_ps(drow + i)));
        const __m128 col = _mm_add_ps(vc0, _mm_mul_ps(dd, _mm_loadu_ps(dcol + i)));
        const __m128 h = _mm_add_ps(vch, _mm_mul_ps(dd, _mm_loadu_ps(dy + i)));
        __m128 ok = _mm_and_ps(in_band, _mm_and_ps(_mm_cmpge_ps(row, zero), _mm_cmplt_ps(row, vrows)));
        ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpge_ps(col, zero), _mm_cmplt_ps(col, vcols)));
        const __m128i cell = _mm_add_epi32(mullo(_mm_cvttps_epi32(_mm_and_ps(ok, row)), icols),
                                           _mm_cvttps_epi32(_mm_and_ps(ok, col)));
        const __m128i ob = _mm_srli_epi32(_mm_castps_si128(_mm_cmpgt_ps(h, vhob)), 31);
        const __m128i val = _mm_add_epi32(_mm_add_epi32(cell, cell), ob), m = _mm_castps_si128(ok);
        _mm_storeu_si128((__m128i *)(code + i), _mm_or_si128(_mm_and_si128(m, val), _mm_andnot_si128(m, ones)));
    }
#endif
    for (; i < p; i++) {
        const float di = d[i];
        const int in_band = (di >= lo[i]) & (di <= hi[i]);
        band += in_band;
        const float dd = in_band ? di : 0.0f;
        const float row = r0 + dd * drow[i], col = c0 + dd * dcol[i];
        const int ok = in_band & (row >= 0.0f) & (row < frows) & (col >= 0.0f) & (col < fcols);
        const float h = ch + dd * dy[i];
        const int32_t cell = (int32_t)(ok ? row : 0.0f) * cols + (int32_t)(ok ? col : 0.0f);
        code[i] = ok ? 2 * cell + (h > h_obstacle) : -1;
    }
    return band;
}

/* Leave the class-count scratch clean for the next call after an error (its non-zero entries are listed). */
static void clean(uint32_t *counts, const int32_t *records, int32_t nrec, int32_t classes) {
    for (int32_t j = 0; j < nrec; j++) counts[(size_t)records[2 * j] * classes + records[2 * j + 1]] = 0;
}

/* The slot of ``cell`` in the current view (stamp ``tok``): a new one at its first touch. */
static inline __attribute__((always_inline)) int32_t cell_slot(int32_t cell, uint32_t *mark, uint32_t tok,
                                                              int32_t *slot_of, int32_t *slots) {
    uint32_t *m = mark + 2 * (size_t)cell;
    if (m[0] != tok) {
        m[0] = tok;
        m[1] = (uint32_t)*slots;
        int32_t *e = slot_of + S_SIZE * *slots;
        e[S_CELL] = cell;
        e[S_C1] = -1;
        (*slots)++;
    }
    return (int32_t)m[1];
}

/* The class of an obstacle point from its label (through the lookup when there is one, with numpy's rule for
 * negative indices), or -1 (a label outside the lookup) / -2 (a class outside [0, classes)) in *err. */
static inline __attribute__((always_inline)) int64_t label_class(int64_t label, const void *lookup, int64_t lookup_len,
                                                                 int lookup_kind, int32_t classes, int *err) {
    int64_t c = label;
    if (lookup_kind) {
        if (c < 0) c += lookup_len;
        if (c < 0 || c >= lookup_len) { *err = -1; return -1; }
        c = read_int(lookup, lookup_kind, (size_t)c);
    }
    if (c < 0 || c >= classes) { *err = -2; return -1; }
    return c;
}

/* ``n`` obstacle points of class ``c`` in slot ``slot``: its first class is counted in the slot itself, the
 * others in the per-slot class counts (a record listed at a class's first count there). */
static inline __attribute__((always_inline)) void add_class(int32_t *slot_of, int32_t slot, int32_t c, int32_t n,
                                                            int32_t classes, uint32_t *counts, int32_t *records,
                                                            int32_t *nrec) {
    int32_t *e = slot_of + S_SIZE * slot;
    if (e[S_C1] == c) {
        e[S_N1] += n;
    } else if (e[S_C1] < 0) {
        e[S_C1] = c;
        e[S_N1] = n;
    } else {
        uint32_t *k = counts + (size_t)slot * classes + c;
        if (*k == 0) {
            records[2 * *nrec] = slot;
            records[2 * *nrec + 1] = c;
            (*nrec)++;
        }
        *k += (uint32_t)n;
    }
}

/* Pass 2 of a view: first touch of each cell (stamp -> a slot), and the obstacle points' classes. Most
 * cells see one class per view: a slot counts its first class itself (S_N1), other classes go to the
 * per-slot class counts (reset through the records of them). A run of equal triangles (a wall's pixel
 * column) is looked up once. 0, or -1 / -2 as somgen_vote returns them. */
static inline __attribute__((always_inline)) int touch(
    size_t p, const int32_t *code, uint32_t *mark, uint32_t tok, int32_t *slot_of, const void *labels,
    int label_kind, size_t base, const void *lookup, int64_t lookup_len, int lookup_kind, int32_t classes,
    uint32_t *counts, int32_t *records, int32_t *slots_out, int32_t *nrec_out) {
    int32_t slots = 0, nrec = 0, last = -1, slot = -1;
    int err = 0;
    int64_t last_label = -1, c = -1;
    for (size_t i = 0; i < p && !err; i++) {
        const int32_t ci = code[i];
        if (ci < 0) continue;
        const int32_t cell = ci >> 1;
        if (cell != last) {
            slot = cell_slot(cell, mark, tok, slot_of, &slots);
            last = cell;
        }
        if (ci & 1) {
            const int64_t label = read_int(labels, label_kind, base + i);
            if (label != last_label || c < 0) {
                c = label_class(label, lookup, lookup_len, lookup_kind, classes, &err);
                if (err) break;
                last_label = label;
            }
            add_class(slot_of, slot, (int32_t)c, 1, classes, counts, records, &nrec);
        }
    }
    if (err) clean(counts, records, nrec, classes);
    *slots_out = slots;
    *nrec_out = nrec;
    return err;
}

#ifdef SOMGEN_AVX2
/* One run of touch_runs: len rays of code ci (>= 0 only: else nothing) whose obstacle points hit triangle
 * label. The same updates as len rays through touch(), with additions of len. */
static inline __attribute__((always_inline)) int run_vote(
    int32_t ci, uint32_t label, int32_t len, uint32_t *mark, uint32_t tok, int32_t *slot_of, const void *lookup,
    int64_t lookup_len, int lookup_kind, int32_t classes, uint32_t *counts, int32_t *records, int32_t *slots,
    int32_t *nrec, int32_t *last, int32_t *slot) {
    if (ci < 0) return 0;
    const int32_t cell = ci >> 1;
    if (cell != *last) {
        *slot = cell_slot(cell, mark, tok, slot_of, slots);
        *last = cell;
    }
    if (!(ci & 1)) return 0;
    int err = 0;
    const int64_t c = label_class((int64_t)label, lookup, lookup_len, lookup_kind, classes, &err);
    if (!err) add_class(slot_of, *slot, (int32_t)c, len, classes, counts, records, nrec);
    return err;
}

/* The key of a ray within a run: its triangle where it is an obstacle point (code >= 0 and odd), else all
 * ones (free-space points and rays out of the band: the triangle does not matter). */
static inline uint32_t run_key(int32_t ci, const uint32_t *labels, size_t i) {
    return (ci >= 0 && (ci & 1)) ? labels[i] : 0xFFFFFFFFu;
}

/* Pass 2 of a view (touch() for uint32 triangle ids and an int8 / int16 class lookup, AVX2): run starts,
 * where the code or the key changes, are found 8 rays at a time; each run then votes once. */
__attribute__((target("avx2"))) static int touch_runs(
    size_t p, const int32_t *code, const uint32_t *labels, uint32_t *mark, uint32_t tok, int32_t *slot_of,
    const void *lookup, int64_t lookup_len, int lookup_kind, int32_t classes, uint32_t *counts, int32_t *records,
    int32_t *slots_out, int32_t *nrec_out) {
    int32_t slots = 0, nrec = 0, last = -1, slot = -1, err = 0;
    size_t start = 0, i = 1;
    int32_t cs = p ? code[0] : -1;
    uint32_t ks = p ? run_key(cs, labels, 0) : 0u;
    const __m256i one = _mm256_set1_epi32(1), ones = _mm256_set1_epi32(-1);
    for (; i + 8 <= p && !err; i += 8) {
        const __m256i c0 = _mm256_loadu_si256((const __m256i *)(code + i));
        const __m256i c1 = _mm256_loadu_si256((const __m256i *)(code + i - 1));
        const __m256i ob0 = _mm256_and_si256(_mm256_cmpgt_epi32(c0, ones), _mm256_cmpeq_epi32(_mm256_and_si256(c0, one), one));
        const __m256i ob1 = _mm256_and_si256(_mm256_cmpgt_epi32(c1, ones), _mm256_cmpeq_epi32(_mm256_and_si256(c1, one), one));
        const __m256i k0 = _mm256_or_si256(_mm256_and_si256(ob0, _mm256_loadu_si256((const __m256i *)(labels + i))),
                                           _mm256_andnot_si256(ob0, ones));
        const __m256i k1 = _mm256_or_si256(_mm256_and_si256(ob1, _mm256_loadu_si256((const __m256i *)(labels + i - 1))),
                                           _mm256_andnot_si256(ob1, ones));
        const __m256i same = _mm256_and_si256(_mm256_cmpeq_epi32(c0, c1), _mm256_cmpeq_epi32(k0, k1));
        unsigned starts = ~(unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(same)) & 0xFFu;
        while (starts && !err) {
            const size_t j = i + (size_t)__builtin_ctz(starts);
            starts &= starts - 1;
            err = run_vote(cs, ks, (int32_t)(j - start), mark, tok, slot_of, lookup, lookup_len, lookup_kind, classes,
                           counts, records, &slots, &nrec, &last, &slot);
            start = j;
            cs = code[j];
            ks = run_key(cs, labels, j);
        }
    }
    for (; i < p && !err; i++) {
        const int32_t c = code[i];
        const uint32_t k = run_key(c, labels, i);
        if (c == cs && k == ks) continue;
        err = run_vote(cs, ks, (int32_t)(i - start), mark, tok, slot_of, lookup, lookup_len, lookup_kind, classes,
                       counts, records, &slots, &nrec, &last, &slot);
        start = i;
        cs = c;
        ks = k;
    }
    if (!err && p)
        err = run_vote(cs, ks, (int32_t)(p - start), mark, tok, slot_of, lookup, lookup_len, lookup_kind, classes,
                       counts, records, &slots, &nrec, &last, &slot);
    if (err) clean(counts, records, nrec, classes);
    *slots_out = slots;
    *nrec_out = nrec;
    return err;
}
#endif

/* Vote nviews views of p rays each. depth: (nviews * p) floats; labels: the class of each ray, or with a
 * lookup (lookup_kind != 0) an index into lookup (numpy rules: negative indices count from the end).
 * consts: NCONST rows of period floats, ray r of view v uses column (first + v * p + r) % period (p
 * divides period; first: the rays before this share of the batch). view: (nviews, 3) floats: the view's
 * continuous row and column of its origin and its camera height above the floor.
 * Returns the number of points in the band, -1 for a label outside the lookup, -2 for a class outside
 * [0, classes). Scratch, owned by the caller and reused across calls: mark (2 * cells: stamp of the view
 * that last touched the cell, its slot in that view), token (the last stamp used), slot_of (S_SIZE per
 * slot), records (2 per pixel: slot and class of a non-zero entry of counts), counts (slots * classes
 * class counts beyond a slot's first class, all zero between views), code (p: pass 1's codes). */
int64_t somgen_vote(size_t nviews, size_t p, size_t period, size_t first, const float *depth, const void *labels,
                    int label_kind, const void *lookup, int64_t lookup_len, int lookup_kind,
                    const float *consts, const float *view, int32_t rows, int32_t cols, int32_t classes,
                    float h_obstacle, void *n_obs, void *votes, int count_size, int atomic,
                    uint32_t *mark, uint32_t *token, int32_t *slot_of, int32_t *records,
                    uint32_t *counts, int32_t *code, size_t cells) {
    const float frows = (float)rows, fcols = (float)cols;
    int64_t band = 0;
    /* Views in heading-major order when the constants repeat (a block's cycle of headings): the
     * constants of one heading stay in cache across its views. Counts are sums: the order is free. */
    const size_t cycle = period / p;
    const int by_heading = cycle > 1 && cycle <= nviews;
    for (size_t step = 0; step < nviews; step++) {
        size_t v = step;
        if (by_heading) {
            /* step -> the left-th of the views g, g + cycle, ... (one heading: the same constants) */
            size_t per = nviews / cycle, extra = nviews % cycle, g = 0, left = step;
            for (; g < cycle; g++) {
                size_t here = per + (g < extra);
                if (left < here) break;
                left -= here;
            }
            v = g + left * cycle;
        }
        uint32_t tok = ++*token;
        if (tok == 0) { /* wrapped after 2^32 views: forget every stamp */
            for (size_t c = 0; c < cells; c++) mark[2 * c] = 0;
            tok = ++*token;
        }
        const size_t base = v * p, col0 = (first + base) % period;
        band += codes(p, depth + base, consts + LO * period + col0, consts + HI * period + col0,
                      consts + DROW * period + col0, consts + DCOL * period + col0, consts + DY * period + col0,
                      view[3 * v], view[3 * v + 1], view[3 * v + 2], frows, fcols, cols, h_obstacle, code);
        /* Pass 2, inlined with the dtypes of build-som's labels (triangle ids and a class lookup) as
         * constants, else generic. */
        int32_t slots, nrec;
        int err;
#ifdef SOMGEN_AVX2
        if (label_kind == -4 && (lookup_kind == 1 || lookup_kind == 2) && __builtin_cpu_supports("avx2"))
            err = touch_runs(p, code, (const uint32_t *)labels + base, mark, tok, slot_of, lookup, lookup_len,
                             lookup_kind, classes, counts, records, &slots, &nrec);
        else
#endif
        if (label_kind == -4 && lookup_kind == 1)
            err = touch(p, code, mark, tok, slot_of, labels, -4, base, lookup, lookup_len, 1, classes, counts,
                        records, &slots, &nrec);
        else if (label_kind == -4 && lookup_kind == 2)
            err = touch(p, code, mark, tok, slot_of, labels, -4, base, lookup, lookup_len, 2, classes, counts,
                        records, &slots, &nrec);
        else
            err = touch(p, code, mark, tok, slot_of, labels, label_kind, base, lookup, lookup_len, lookup_kind,
                        classes, counts, records, &slots, &nrec);
        if (err) return err;
        /* Majority per slot: its first class, then every other class it counted (ties: lowest class) */
        for (int32_t s = 0; s < slots; s++) {
            int32_t *e = slot_of + S_SIZE * s;
            e[S_BEST_C] = e[S_C1];
            e[S_BEST_N] = e[S_C1] < 0 ? 0 : e[S_N1];
        }
        for (int32_t j = 0; j < nrec; j++) {
            const int32_t s = records[2 * j], c = records[2 * j + 1];
            uint32_t *k = counts + (size_t)s * classes + c;
            const int32_t n = (int32_t)*k;
            int32_t *e = slot_of + S_SIZE * s;
            if (n > e[S_BEST_N] || (n == e[S_BEST_N] && c < e[S_BEST_C])) {
                e[S_BEST_N] = n;
                e[S_BEST_C] = c;
            }
            *k = 0;
        }
        for (int32_t s = 0; s < slots; s++) {
            const int32_t *e = slot_of + S_SIZE * s;
            const size_t cell = (size_t)e[S_CELL];
            count(n_obs, count_size, atomic, cell);
            if (e[S_BEST_N]) count(votes, count_size, atomic, cell * (size_t)classes + (size_t)e[S_BEST_C]);
        }
    }
    return band;
}
