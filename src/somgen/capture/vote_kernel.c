/* somgen's fused vote (capture/vote.py has the rules and the numpy reference it equals to the count).
 *
 * Per view: each ray's band test (two comparisons of the depth against the ray's band bounds) and the cell
 * of its point, then one n_obs count per cell the view touched and, for cells with points above the
 * obstacle height, one vote for their most frequent class (ties: the lowest class index).
 * build-som's labels (uint32 triangle ids and an int8 / int16 class lookup) take the run path (below): rays
 * are grouped into runs of the same cell and triangle with vector compares, and each run is counted once,
 * with no branch per ray or per run. Other labels take two passes: codes (vectorised), then per ray the first
 * touch of a cell in this view (a per-cell stamp) and a (cell slot, class) record, with a per-slot class
 * count scratch reset record by record. No float temporaries leave registers; every float operation is the
 * one numpy does in float32 (compiled with -ffp-contract=off: no FMA), so the cells are the same to the bit.
 * Counts are integer additions (atomic when several threads share the arrays): they commute, so the result
 * does not depend on how views are split over threads, nor on the path or the vector width.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Fields of a slot (a cell touched by the current view): its cell, the best class count so far and
 * that class, its first class and that class's count. */
enum { S_CELL, S_BEST_N, S_BEST_C, S_C1, S_N1, S_SIZE };

/* Rows of the per-ray constants: band bounds lo, hi; cell steps drow, dcol; vertical direction dy. */
enum { LO, HI, DROW, DCOL, DY, NCONST };

/* The inputs of one view's rays: depths, per-ray constants, triangle ids (the run path), the view's origin
 * cell and camera height, the window and the obstacle height. */
typedef struct {
    const float *d, *lo, *hi, *drow, *dcol, *dy;
    const uint32_t *lab;
    float r0, c0, ch, frows, fcols, h_obstacle;
    int32_t cols;
} View;

/* Ray i's code: 2 cell + (point above the obstacle height), or -1 for a point outside the band or the window
 * (depths outside the band are zeroed before they reach the cell: no inf into the integer conversion);
 * *in_band: whether its depth is in the band. */
static inline int32_t ray_code(const View *w, size_t i, int *in_band) {
    const float di = w->d[i];
    *in_band = (di >= w->lo[i]) & (di <= w->hi[i]);
    const float dd = *in_band ? di : 0.0f;
    const float row = w->r0 + dd * w->drow[i], col = w->c0 + dd * w->dcol[i];
    const int ok = *in_band & (row >= 0.0f) & (row < w->frows) & (col >= 0.0f) & (col < w->fcols);
    const float h = w->ch + dd * w->dy[i];
    const int32_t cell = (int32_t)(ok ? row : 0.0f) * w->cols + (int32_t)(ok ? col : 0.0f);
    return ok ? 2 * cell + (h > w->h_obstacle) : -1;
}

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
/* The codes of rays i .. i + 7 as ray_code() makes them, for CPUs with AVX2 (chosen at run time: the
 * portable build runs anywhere), and in *ob the lanes above the obstacle height; *nb += rays in the band.
 * Separate multiply and add (no FMA): the same float32 results. */
__attribute__((target("avx2"))) static inline __attribute__((always_inline)) __m256i code8(const View *w, size_t i,
                                                                                         __m256i *ob, int64_t *nb) {
    const __m256 zero = _mm256_setzero_ps();
    const __m256 di = _mm256_loadu_ps(w->d + i);
    const __m256 in_band = _mm256_and_ps(_mm256_cmp_ps(di, _mm256_loadu_ps(w->lo + i), _CMP_GE_OQ),
                                         _mm256_cmp_ps(di, _mm256_loadu_ps(w->hi + i), _CMP_LE_OQ));
    *nb += __builtin_popcount((unsigned)_mm256_movemask_ps(in_band));
    const __m256 dd = _mm256_and_ps(in_band, di);
    const __m256 row = _mm256_add_ps(_mm256_set1_ps(w->r0), _mm256_mul_ps(dd, _mm256_loadu_ps(w->drow + i)));
    const __m256 col = _mm256_add_ps(_mm256_set1_ps(w->c0), _mm256_mul_ps(dd, _mm256_loadu_ps(w->dcol + i)));
    const __m256 h = _mm256_add_ps(_mm256_set1_ps(w->ch), _mm256_mul_ps(dd, _mm256_loadu_ps(w->dy + i)));
    __m256 ok = _mm256_and_ps(in_band, _mm256_and_ps(_mm256_cmp_ps(row, zero, _CMP_GE_OQ),
                                                     _mm256_cmp_ps(row, _mm256_set1_ps(w->frows), _CMP_LT_OQ)));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(col, zero, _CMP_GE_OQ),
                                         _mm256_cmp_ps(col, _mm256_set1_ps(w->fcols), _CMP_LT_OQ)));
    const __m256i cell = _mm256_add_epi32(
        _mm256_mullo_epi32(_mm256_cvttps_epi32(_mm256_and_ps(ok, row)), _mm256_set1_epi32(w->cols)),
        _mm256_cvttps_epi32(_mm256_and_ps(ok, col)));
    *ob = _mm256_castps_si256(_mm256_and_ps(ok, _mm256_cmp_ps(h, _mm256_set1_ps(w->h_obstacle), _CMP_GT_OQ)));
    const __m256i m = _mm256_castps_si256(ok);
    return _mm256_or_si256(_mm256_and_si256(m, _mm256_sub_epi32(_mm256_add_epi32(cell, cell), *ob)),
                           _mm256_andnot_si256(m, _mm256_set1_epi32(-1)));
}

/* codes() 8 rays at a time; *done: the rays coded. */
__attribute__((target("avx2"))) static int64_t codes_avx2(const View *w, size_t p, int32_t *restrict code, size_t *done) {
    int64_t band = 0;
    size_t i = 0;
    __m256i ob;
    for (; i + 8 <= p; i += 8) _mm256_storeu_si256((__m256i *)(code + i), code8(w, i, &ob, &band));
    *done = i;
    return band;
}
#endif

/* Rays at a time of the run path's step 1 on this CPU with this build (16: AVX-512, 8: AVX2, 1), found once
 * at load (width_init, below): every dispatch (rays, merge, majority, the generic path's codes) follows it. */
static int WIDTH = 1;

/* Pass 1 of a view, without branches: per ray its ray_code(). SSE2 (every x86-64) does 4 rays at a time with
 * the same IEEE float32 operations as the scalar loop, which does the rest and every other machine
 * (-DSOMGEN_NO_AVX2 / -DSOMGEN_SCALAR leave the wider paths out: the tests compare all of them). */
static int64_t codes(const View *w, size_t p, int32_t *restrict code) {
    int64_t band = 0;
    size_t i = 0;
#ifdef SOMGEN_AVX2
    if (WIDTH >= 8) band = codes_avx2(w, p, code, &i);
#endif
#if defined(__SSE2__) && !defined(SOMGEN_SCALAR)
    const float *restrict d = w->d, *restrict lo = w->lo, *restrict hi = w->hi;
    const float *restrict drow = w->drow, *restrict dcol = w->dcol, *restrict dy = w->dy;
    const __m128 vr0 = _mm_set1_ps(w->r0), vc0 = _mm_set1_ps(w->c0), vch = _mm_set1_ps(w->ch), zero = _mm_setzero_ps();
    const __m128 vrows = _mm_set1_ps(w->frows), vcols = _mm_set1_ps(w->fcols), vhob = _mm_set1_ps(w->h_obstacle);
    const __m128i icols = _mm_set1_epi32(w->cols), ones = _mm_set1_epi32(-1);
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
        int in_band;
        code[i] = ray_code(w, i, &in_band);
        band += in_band;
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

/* The run path, for build-som's labels (uint32 triangle ids and an int8 / int16 class lookup): four steps per
 * view, with no branch per ray or per run.
 *   1. rays: each ray's code (as pass 1 makes it) and key (its triangle where it is an obstacle point, else
 *      all ones); the start, code and key of each run of rays with the same code and key are listed
 *      (AVX-512 16 rays at a time, AVX2 8, else one);
 *   2. runs: each run's class from its triangle (free space and rays out of the band: the column ``classes``),
 *      and runs of the same code and class merged (in place);
 *   3. owners: each cell's owner is its last run (stores only); each run adds its length to its owner's row of
 *      class counts (``cp`` columns, dense). Rays out of the band or the window belong to the cell ``cells``
 *      past the map, which is never counted;
 *   4. cells: each owner gives its cell one n_obs count and, when its row counted obstacle points, one vote
 *      for the most frequent class (ties: the lowest), and zeroes the row.
 * On bench_vote.py's floor a view of 16,384 rays makes about 3,370 runs, 1,410 once merged, on 580 cells. */
#define RUN_PAD 16 /* vector stores write up to 16 entries past the last one */

typedef struct {
    int32_t *start; /* (p + RUN_PAD + 1): each run's first ray (after step 3: the owners) */
    int32_t *code;  /* (p + RUN_PAD): each run's code */
    uint32_t *key;  /* (p + RUN_PAD): each run's key (after step 2: its class) */
} Runs;

static inline uint32_t ray_key(int32_t ci, uint32_t label) { return (ci >= 0 && (ci & 1)) ? label : 0xFFFFFFFFu; }

/* Write a run (first ray, code, key) at n, the slot after the last run listed: it is listed (n + 1 returned)
 * where its code or key differs from the last run's (*pc, *pk, then its own), else the next one overwrites it. */
static inline size_t push_run(Runs runs, size_t n, int32_t start, int32_t code, uint32_t key, int32_t *pc,
                              uint32_t *pk) {
    runs.start[n] = start;
    runs.code[n] = code;
    runs.key[n] = key;
    n += (code != *pc) | (key != *pk);
    *pc = code;
    *pk = key;
    return n;
}

/* Step 1 for rays [i, p) one at a time, after a ray of code pc and key pk, listing runs from n; the number of
 * runs then. */
static size_t rays_scalar(const View *w, size_t i, size_t p, int32_t pc, uint32_t pk, Runs runs, size_t n,
                          int64_t *band) {
    int64_t nb = 0;
    for (; i < p; i++) {
        int in_band;
        const int32_t ci = ray_code(w, i, &in_band);
        const uint32_t k = ray_key(ci, w->lab[i]);
        nb += in_band;
        n = push_run(runs, n, (int32_t)i, ci, k, &pc, &pk);
    }
    *band += nb;
    return n;
}

#ifdef SOMGEN_AVX2
static uint32_t LANES[256]; /* the set bits of an 8-bit mask as 4-bit lane numbers, lowest first */
__attribute__((constructor)) static void lanes_init(void) {
    for (unsigned m = 0; m < 256; m++) {
        uint32_t v = 0;
        for (unsigned b = 0, k = 0; b < 8; b++)
            if (m >> b & 1) v |= b << (4 * k++);
        LANES[m] = v;
    }
}

/* Step 1, 8 rays at a time: the runs left-packed through LANES. */
__attribute__((target("avx2"))) static size_t rays_avx2(const View *w, size_t p, Runs runs, int64_t *band) {
    size_t i = 0, n = 0;
    int64_t nb = 0;
    const __m256i ones = _mm256_set1_epi32(-1);
    const __m256i shifts = _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28), nibble = _mm256_set1_epi32(15);
    const __m256i back = _mm256_setr_epi32(7, 0, 1, 2, 3, 4, 5, 6);  /* lane j <- lane j - 1 (lane 0 <- 7) */
    __m256i pc = _mm256_set1_epi32(-2), pk = ones; /* lane 7: the code and key of the ray before (-2: none) */
    for (; i + 8 <= p; i += 8) {
        _mm_prefetch((const char *)(w->d + i + 1024), _MM_HINT_T0);  /* a page ahead: prefetchers stop at pages */
        _mm_prefetch((const char *)(w->lab + i + 1024), _MM_HINT_T0);
        __m256i ob;
        const __m256i code = code8(w, i, &ob, &nb);
        const __m256i key = _mm256_or_si256(_mm256_and_si256(ob, _mm256_loadu_si256((const __m256i *)(w->lab + i))),
                                            _mm256_andnot_si256(ob, ones));
        const __m256i prev_c = _mm256_blend_epi32(_mm256_permutevar8x32_epi32(code, back),
                                                  _mm256_permutevar8x32_epi32(pc, back), 1);
        const __m256i prev_k = _mm256_blend_epi32(_mm256_permutevar8x32_epi32(key, back),
                                                  _mm256_permutevar8x32_epi32(pk, back), 1);
        const __m256i same = _mm256_and_si256(_mm256_cmpeq_epi32(code, prev_c), _mm256_cmpeq_epi32(key, prev_k));
        const unsigned s = ~(unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(same)) & 0xFFu;
        const __m256i lanes = _mm256_and_si256(_mm256_srlv_epi32(_mm256_set1_epi32((int)LANES[s]), shifts), nibble);
        _mm256_storeu_si256((__m256i *)(runs.start + n), _mm256_add_epi32(lanes, _mm256_set1_epi32((int)i)));
        _mm256_storeu_si256((__m256i *)(runs.code + n), _mm256_permutevar8x32_epi32(code, lanes));
        _mm256_storeu_si256((__m256i *)(runs.key + n), _mm256_permutevar8x32_epi32(key, lanes));
        n += (size_t)__builtin_popcount(s);
        pc = code;
        pk = key;
    }
    *band += nb;
    const int32_t lc = i ? _mm256_extract_epi32(pc, 7) : -2;
    const uint32_t lk = i ? (uint32_t)_mm256_extract_epi32(pk, 7) : 0xFFFFFFFFu;
    return rays_scalar(w, i, p, lc, lk, runs, n, band);
}

#ifndef SOMGEN_NO_AVX512
#define SOMGEN_AVX512 1
#define AVX512 __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl")))
/* Step 1 for the 16 rays from i whose lanes are set in t: the code and key of the last (lane 15) in *pc, *pk. */
AVX512 static inline __attribute__((always_inline)) size_t rays16(const View *w, size_t i, __mmask16 t, __m512i *pc,
                                                                  __m512i *pk, Runs runs, size_t n, int64_t *nb) {
    const __m512 zero = _mm512_setzero_ps();
    const __m512i ones = _mm512_set1_epi32(-1);
    const __m512i iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    _mm_prefetch((const char *)(w->d + i + 1024), _MM_HINT_T0);  /* a page ahead: prefetchers stop at pages */
    _mm_prefetch((const char *)(w->lab + i + 1024), _MM_HINT_T0);
    const __m512 di = _mm512_maskz_loadu_ps(t, w->d + i);
    __mmask16 in_band = _mm512_mask_cmp_ps_mask(t, di, _mm512_maskz_loadu_ps(t, w->lo + i), _CMP_GE_OQ);
    in_band = _mm512_mask_cmp_ps_mask(in_band, di, _mm512_maskz_loadu_ps(t, w->hi + i), _CMP_LE_OQ);
    *nb += __builtin_popcount((unsigned)in_band);
    const __m512 dd = _mm512_maskz_mov_ps(in_band, di);
    const __m512 row = _mm512_add_ps(_mm512_set1_ps(w->r0), _mm512_mul_ps(dd, _mm512_maskz_loadu_ps(t, w->drow + i)));
    const __m512 col = _mm512_add_ps(_mm512_set1_ps(w->c0), _mm512_mul_ps(dd, _mm512_maskz_loadu_ps(t, w->dcol + i)));
    const __m512 h = _mm512_add_ps(_mm512_set1_ps(w->ch), _mm512_mul_ps(dd, _mm512_maskz_loadu_ps(t, w->dy + i)));
    __mmask16 ok = _mm512_mask_cmp_ps_mask(in_band, row, zero, _CMP_GE_OQ);
    ok = _mm512_mask_cmp_ps_mask(ok, row, _mm512_set1_ps(w->frows), _CMP_LT_OQ);
    ok = _mm512_mask_cmp_ps_mask(ok, col, zero, _CMP_GE_OQ);
    ok = _mm512_mask_cmp_ps_mask(ok, col, _mm512_set1_ps(w->fcols), _CMP_LT_OQ);
    const __m512i cell = _mm512_add_epi32(
        _mm512_mullo_epi32(_mm512_cvttps_epi32(_mm512_maskz_mov_ps(ok, row)), _mm512_set1_epi32(w->cols)),
        _mm512_cvttps_epi32(_mm512_maskz_mov_ps(ok, col)));
    const __mmask16 ob = _mm512_mask_cmp_ps_mask(ok, h, _mm512_set1_ps(w->h_obstacle), _CMP_GT_OQ);
    const __m512i c2 = _mm512_add_epi32(cell, cell);
    const __m512i code = _mm512_mask_mov_epi32(ones, ok, _mm512_mask_add_epi32(c2, ob, c2, _mm512_set1_epi32(1)));
    const __m512i key = _mm512_mask_loadu_epi32(ones, ob, w->lab + i);
    const __mmask16 s = (_mm512_cmpneq_epi32_mask(code, _mm512_alignr_epi32(code, *pc, 15)) |
                         _mm512_cmpneq_epi32_mask(key, _mm512_alignr_epi32(key, *pk, 15))) & t;
    _mm512_storeu_si512(runs.start + n, _mm512_maskz_compress_epi32(s, _mm512_add_epi32(iota, _mm512_set1_epi32((int)i))));
    _mm512_storeu_si512(runs.code + n, _mm512_maskz_compress_epi32(s, code));
    _mm512_storeu_si512(runs.key + n, _mm512_maskz_compress_epi32(s, key));
    *pc = code;
    *pk = key;
    return n + (size_t)__builtin_popcount((unsigned)s);
}

/* Step 1, 16 rays at a time (the last ones masked). */
AVX512 static size_t rays_avx512(const View *w, size_t p, Runs runs, int64_t *band) {
    size_t i = 0, n = 0;
    int64_t nb = 0;
    __m512i pc = _mm512_set1_epi32(-2), pk = _mm512_set1_epi32(-1);
    for (; i + 16 <= p; i += 16) n = rays16(w, i, 0xFFFF, &pc, &pk, runs, n, &nb);
    if (i < p) n = rays16(w, i, (__mmask16)((1u << (p - i)) - 1), &pc, &pk, runs, n, &nb);
    *band += nb;
    return n;
}
#endif
#endif

/* WIDTH from the CPU, once, at load. */
__attribute__((constructor)) static void width_init(void) {
#ifdef SOMGEN_AVX512
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
        __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl")) {
        WIDTH = 16;
        return;
    }
#endif
#ifdef SOMGEN_AVX2
    if (__builtin_cpu_supports("avx2")) WIDTH = 8;
#endif
}

/* WIDTH, for the tests. */
int somgen_vote_width(void) { return WIDTH; }

/* Step 1 of a view: its runs (start[n] = p); n. */
static size_t view_runs(const View *w, size_t p, Runs runs, int64_t *band) {
    size_t n;
#ifdef SOMGEN_AVX512
    if (WIDTH == 16) n = rays_avx512(w, p, runs, band);
    else
#endif
#ifdef SOMGEN_AVX2
    if (WIDTH == 8) n = rays_avx2(w, p, runs, band);
    else
#endif
        n = rays_scalar(w, 0, p, -2, 0xFFFFFFFFu, runs, 0, band);
    runs.start[n] = (int32_t)p;
    return n;
}


/* Step 2 one run at a time: the number of merged runs; errors in *bad (1: a triangle outside the lookup, 2: a
 * class outside [0, classes)). */
static size_t merge_scalar(size_t n, Runs runs, const void *lookup, uint64_t lookup_len, int lookup_kind,
                           int32_t classes, unsigned *bad) {
    unsigned b = 0;
    size_t w = 0;
    int32_t lc = -2;
    uint32_t lk = 0xFFFFFFFFu;
    for (size_t r = 0; r < n; r++) {
        const int32_t s = runs.start[r], ci = runs.code[r];
        const uint32_t k = runs.key[r];
        const int ob = (ci >= 0) & ci, in_lookup = ob & ((uint64_t)k < lookup_len);
        const int32_t c = (int32_t)read_int(lookup, lookup_kind, in_lookup ? k : 0);
        const int good = in_lookup & (c >= 0) & (c < classes);
        b |= (unsigned)(ob & !in_lookup) | (unsigned)((in_lookup & !good) << 1);
        w = push_run(runs, w, s, ci, (uint32_t)(good ? c : classes), &lc, &lk);
    }
    *bad |= b;
    return w;
}

#ifdef SOMGEN_AVX512
/* Step 2, 16 runs at a time, the classes gathered (but those of the lookup's last entries, where a 4-byte
 * gather would read past its end: looked up one at a time). */
AVX512 static size_t merge_avx512(size_t n, Runs runs, const void *lookup, uint64_t lookup_len, int lookup_kind,
                                  int32_t classes, unsigned *bad) {
    size_t w = 0;
    const uint64_t wide = lookup_kind == 1 ? 4 : 2;  /* entries one 4-byte gather reads */
    const __m512i ones = _mm512_set1_epi32(-1), one = _mm512_set1_epi32(1), vclasses = _mm512_set1_epi32(classes);
    const __m512i vlen = _mm512_set1_epi32((int)lookup_len);
    const __m512i vsafe = _mm512_set1_epi32(lookup_len >= wide ? (int)(lookup_len - wide + 1) : 0);
    const int shift = lookup_kind == 1 ? 24 : 16;
    __m512i pc = _mm512_set1_epi32(-2), pk = ones;
    __mmask16 bad1 = 0, bad2 = 0;
    for (size_t r = 0; r < n; r += 16) {
        const __mmask16 t = n - r >= 16 ? (__mmask16)0xFFFF : (__mmask16)((1u << (n - r)) - 1);
        const __m512i ci = _mm512_mask_loadu_epi32(ones, t, runs.code + r);
        const __mmask16 ob = _mm512_mask_cmpgt_epi32_mask(t, ci, ones) & _mm512_test_epi32_mask(ci, one);
        const __m512i k = _mm512_maskz_loadu_epi32(ob, runs.key + r);
        const __mmask16 in_lookup = _mm512_mask_cmplt_epu32_mask(ob, k, vlen);
        const __mmask16 safe = _mm512_mask_cmplt_epu32_mask(in_lookup, k, vsafe);
        const __m512i raw = lookup_kind == 1 ? _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), safe, k, lookup, 1)
                                             : _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), safe, k, lookup, 2);
        __m512i c = _mm512_sra_epi32(_mm512_sll_epi32(raw, _mm_cvtsi32_si128(shift)), _mm_cvtsi32_si128(shift));
        if (in_lookup & ~safe) { /* the lookup's last entries */
            int32_t cs[16];
            uint32_t ks[16];
            _mm512_storeu_si512(cs, c);
            _mm512_storeu_si512(ks, k);
            for (unsigned m = in_lookup & ~safe; m; m &= m - 1) {
                const int j = __builtin_ctz(m);
                cs[j] = (int32_t)read_int(lookup, lookup_kind, ks[j]);
            }
            c = _mm512_loadu_si512(cs);
        }
        const __mmask16 good = _mm512_mask_cmplt_epi32_mask(_mm512_mask_cmpgt_epi32_mask(in_lookup, c, ones), c, vclasses);
        bad1 |= ob & ~in_lookup;
        bad2 |= in_lookup & ~good;
        const __m512i cls = _mm512_mask_mov_epi32(vclasses, good, c);
        const __mmask16 s = (_mm512_cmpneq_epi32_mask(ci, _mm512_alignr_epi32(ci, pc, 15)) |
                             _mm512_cmpneq_epi32_mask(cls, _mm512_alignr_epi32(cls, pk, 15))) & t;
        const __m512i st = _mm512_maskz_loadu_epi32(t, runs.start + r);
        _mm512_storeu_si512(runs.start + w, _mm512_maskz_compress_epi32(s, st));  /* in place: w <= r */
        _mm512_storeu_si512(runs.code + w, _mm512_maskz_compress_epi32(s, ci));
        _mm512_storeu_si512(runs.key + w, _mm512_maskz_compress_epi32(s, cls));
        w += (size_t)__builtin_popcount((unsigned)s);
        pc = ci;
        pk = cls;
    }
    *bad |= (bad1 ? 1u : 0u) | (bad2 ? 2u : 0u);
    return w;
}
#endif

#ifdef SOMGEN_AVX2
/* The majority of a row of class counts as count << 8 | (255 - class) (the largest: the most frequent class,
 * ties the lowest), 0 for none; the row (cp entries, a multiple of 8) left zero. */
__attribute__((target("avx2"))) static uint32_t majority_avx2(uint32_t *row, int32_t classes, int32_t cp) {
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7), low = _mm256_set1_epi32(255);
    __m256i best = _mm256_setzero_si256();
    for (int32_t c = 0; c < cp; c += 8) {
        const __m256i v = _mm256_loadu_si256((const __m256i *)(row + c));
        const __m256i cls = _mm256_add_epi32(lane, _mm256_set1_epi32(c));
        const __m256i key = _mm256_or_si256(_mm256_slli_epi32(v, 8), _mm256_sub_epi32(low, cls));
        best = _mm256_max_epu32(best, _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(classes), cls), key));
        _mm256_storeu_si256((__m256i *)(row + c), _mm256_setzero_si256());
    }
    __m128i m = _mm_max_epu32(_mm256_castsi256_si128(best), _mm256_extracti128_si256(best, 1));
    m = _mm_max_epu32(m, _mm_shuffle_epi32(m, _MM_SHUFFLE(1, 0, 3, 2)));
    m = _mm_max_epu32(m, _mm_shuffle_epi32(m, _MM_SHUFFLE(2, 3, 0, 1)));
    const uint32_t top = (uint32_t)_mm_cvtsi128_si32(m);
    return top >> 8 ? top : 0;
}
#endif

#ifdef SOMGEN_AVX512
/* majority_avx2() 16 classes at a time. */
AVX512 static uint32_t majority_avx512(uint32_t *row, int32_t classes, int32_t cp) {
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const __m512i low = _mm512_set1_epi32(255), vclasses = _mm512_set1_epi32(classes);
    __m512i best = _mm512_setzero_si512();
    for (int32_t c = 0; c < cp; c += 16) {
        const __m512i cls = _mm512_add_epi32(lane, _mm512_set1_epi32(c));
        const __m512i key = _mm512_or_si512(_mm512_slli_epi32(_mm512_loadu_si512(row + c), 8), _mm512_sub_epi32(low, cls));
        best = _mm512_mask_max_epu32(best, _mm512_cmplt_epi32_mask(cls, vclasses), best, key);
        _mm512_storeu_si512(row + c, _mm512_setzero_si512());
    }
    const uint32_t top = _mm512_reduce_max_epu32(best);
    return top >> 8 ? top : 0;
}
#endif

/* The same one class at a time. */
static uint32_t majority_scalar(uint32_t *row, int32_t classes, int32_t cp) {
    uint32_t best = 0;
    for (int32_t c = 0; c < classes; c++) {
        const uint32_t key = row[c] << 8 | (uint32_t)(255 - c);
        best = key > best ? key : best;
    }
    memset(row, 0, sizeof(uint32_t) * (size_t)cp);
    return best >> 8 ? best : 0;
}

typedef uint32_t (*Majority)(uint32_t *row, int32_t classes, int32_t cp);

/* The widest majority this CPU runs. */
static Majority majority(void) {
#ifdef SOMGEN_AVX512
    if (WIDTH == 16) return majority_avx512;
#endif
#ifdef SOMGEN_AVX2
    if (WIDTH == 8) return majority_avx2;
#endif
    return majority_scalar;
}

/* Steps 2-4 of a view's n runs. 0, or -1 / -2 as somgen_vote returns them (then nothing is counted). */
static int count_runs(size_t n, Runs runs, uint32_t *owner, size_t cells, const void *lookup, int64_t lookup_len,
                      int lookup_kind, int32_t classes, uint32_t *dense, void *n_obs, void *votes, int count_size,
                      int atomic) {
    const size_t cp = (size_t)((classes + 16) & ~15), dummy = cells;  /* cp: the classes, then free space */
    unsigned bad = 0;
    const int32_t end = runs.start[n];
    size_t w;
#ifdef SOMGEN_AVX512
    if (WIDTH == 16) w = merge_avx512(n, runs, lookup, (uint64_t)lookup_len, lookup_kind, classes, &bad);
    else
#endif
        w = merge_scalar(n, runs, lookup, (uint64_t)lookup_len, lookup_kind, classes, &bad);
    if (bad) return bad & 1 ? -1 : -2;
    runs.start[w] = end;
    for (size_t r = 0; r < w; r++) {
        const int32_t ci = runs.code[r];
        owner[ci >= 0 ? (size_t)(ci >> 1) : dummy] = (uint32_t)r;
    }
    /* class counts into the owners' rows; the owners listed over the starts, their cells' counts fetched */
    size_t m = 0;
    const char *o_base = (const char *)n_obs, *v_base = (const char *)votes;
    for (size_t r = 0; r < w; r++) {
        const int32_t ci = runs.code[r], len = runs.start[r + 1] - runs.start[r];
        const size_t cell = ci >= 0 ? (size_t)(ci >> 1) : dummy;
        const uint32_t o = owner[cell];
        dense[o * cp + runs.key[r]] += (uint32_t)len;
        runs.start[m] = (int32_t)r;
        m += ci >= 0 && o == (uint32_t)r;
        __builtin_prefetch(o_base + cell * (size_t)count_size, 1);
        __builtin_prefetch(v_base + cell * (size_t)classes * (size_t)count_size, 1);
    }
    const Majority most = majority();
    for (size_t j = 0; j < m; j++) {
        const size_t r = (size_t)runs.start[j], cell = (size_t)(runs.code[r] >> 1);
        const uint32_t best = most(dense + r * cp, classes, (int32_t)cp);
        count(n_obs, count_size, atomic, cell);
        if (best) count(votes, count_size, atomic, cell * (size_t)classes + (255u - (best & 255u)));
    }
    memset(dense + (size_t)owner[dummy] * cp, 0, sizeof(uint32_t) * cp);  /* free space past the map */
    return 0;
}

/* Vote nviews views of p rays each. depth: (nviews * p) floats; labels: the class of each ray, or with a
 * lookup (lookup_kind != 0) an index into lookup (numpy rules: negative indices count from the end).
 * consts: NCONST rows of period floats, ray r of view v uses column (first + v * p + r) % period (p
 * divides period; first: the rays before this share of the batch). view: (nviews, 3) floats: the view's
 * continuous row and column of its origin and its camera height above the floor.
 * Returns the number of points in the band, -1 for a label outside the lookup, -2 for a class outside
 * [0, classes). Scratch, owned by the caller and reused across calls: mark (2 * cells: stamp of the view
 * that last touched the cell, its slot in that view), token (the last stamp used), slot_of (S_SIZE per
 * slot), records (2 per pixel: slot and class of a non-zero entry of counts), counts (slots * classes
 * class counts beyond a slot's first class, all zero between views), code (p: pass 1's codes); for the run
 * path (run_path: uint32 labels, an int8 / int16 lookup of 1 to 2^31 - 1 entries, classes <= 255, p < 2^24),
 * owner (cells + 1), run_buf (3 * (p + RUN_PAD + 1): the Runs) and dense ((p + 1) * cp class counts, cp =
 * classes + 1 rounded up to 16; all zero between views). */
int64_t somgen_vote(size_t nviews, size_t p, size_t period, size_t first, const float *depth, const void *labels,
                    int label_kind, const void *lookup, int64_t lookup_len, int lookup_kind,
                    const float *consts, const float *view, int32_t rows, int32_t cols, int32_t classes,
                    float h_obstacle, void *n_obs, void *votes, int count_size, int atomic,
                    uint32_t *mark, uint32_t *token, int32_t *slot_of, int32_t *records,
                    uint32_t *counts, int32_t *code, uint32_t *owner, int32_t *run_buf, uint32_t *dense,
                    int run_path, size_t cells) {
    const float frows = (float)rows, fcols = (float)cols;
    int64_t band = 0;
    if (p == 0) return 0; /* views without rays: nothing in the band (and no period / p) */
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
        const size_t base = v * p, col0 = (first + base) % period;
        const View w = {depth + base, consts + LO * period + col0, consts + HI * period + col0,
                        consts + DROW * period + col0, consts + DCOL * period + col0, consts + DY * period + col0,
                        run_path ? (const uint32_t *)labels + base : NULL, view[3 * v], view[3 * v + 1], view[3 * v + 2], frows, fcols,
                        h_obstacle, cols};
        if (run_path) {
            const size_t stride = p + RUN_PAD + 1;
            const Runs runs = {run_buf, run_buf + stride, (uint32_t *)run_buf + 2 * stride};
            const int err = count_runs(view_runs(&w, p, runs, &band), runs, owner, cells, lookup, lookup_len,
                                       lookup_kind, classes, dense, n_obs, votes, count_size, atomic);
            if (err) return err;
            continue;
        }
        uint32_t tok = ++*token;   /* the generic path's stamp of this view */
        if (tok == 0) { /* wrapped after 2^32 views: forget every stamp */
            for (size_t c = 0; c < cells; c++) mark[2 * c] = 0;
            tok = ++*token;
        }
        band += codes(&w, p, code);
        /* Pass 2 (labels of any integer dtype, with or without a lookup) */
        int32_t slots, nrec;
        const int err = touch(p, code, mark, tok, slot_of, labels, label_kind, base, lookup, lookup_len, lookup_kind,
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
