/* One query's neighbour row, four candidates at a time, for x86-64 CPUs with AVX2.
 *
 * The same computation as scan_run in _cells.pyx for a uniform radius: d2 = sum_a (q_a - x_a)^2 in the
 * same order of operations (no fused multiply-add), kept if d2 < r2 and the index is not ``me``.
 * Accepted indices are packed to the front of the four lanes with a byte shuffle and stored at once.
 * Reads and writes run up to 3 elements past a run: the caller pads xs, order and buf by 4.
 * sphbc_have_avx2() is 0 on other compilers and CPUs, and the scalar loop in _cells.pyx is used.
 */
#ifndef SPHBC_GATHER_SIMD_H
#define SPHBC_GATHER_SIMD_H
#include <stdint.h>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>

static unsigned char sphbc_pack[16][16];   /* lane mask -> shuffle moving kept lanes to the front */
static int sphbc_pop[16];

static int sphbc_have_avx2(void) {
    int m, lane, b;
    for (m = 0; m < 16; m++) {
        int kept = 0;
        for (lane = 0; lane < 4; lane++)
            if (m >> lane & 1) {
                for (b = 0; b < 4; b++) sphbc_pack[m][4 * kept + b] = (unsigned char)(4 * lane + b);
                kept++;
            }
        sphbc_pop[m] = kept;
        for (; kept < 4; kept++)
            for (b = 0; b < 4; b++) sphbc_pack[m][4 * kept + b] = 0x80;
    }
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
}

__attribute__((target("avx2")))
static int64_t sphbc_gather_avx2(int dim, const double* q, double r2, int64_t me,
                                 const double* xs, int64_t nx, const int32_t* order,
                                 const int32_t* runs, int n_runs, int32_t* buf, int64_t n) {
    static const int tail[5] = {0, 1, 3, 7, 15};
    const __m256d R2 = _mm256_set1_pd(r2), Q0 = _mm256_set1_pd(q[0]);
    const __m256d Q1 = _mm256_set1_pd(dim > 1 ? q[1] : 0.0), Q2 = _mm256_set1_pd(dim > 2 ? q[2] : 0.0);
    const __m128i ME = _mm_set1_epi32((int32_t)me);
    int r;
    for (r = 0; r < n_runs; r++) {
        int32_t k, k1 = runs[2 * r + 1];
        for (k = runs[2 * r]; k < k1; k += 4) {
            __m256d d = _mm256_sub_pd(Q0, _mm256_loadu_pd(xs + k));
            __m256d d2 = _mm256_mul_pd(d, d);
            if (dim > 1) {
                d = _mm256_sub_pd(Q1, _mm256_loadu_pd(xs + nx + k));
                d2 = _mm256_add_pd(d2, _mm256_mul_pd(d, d));
            }
            if (dim > 2) {
                d = _mm256_sub_pd(Q2, _mm256_loadu_pd(xs + 2 * nx + k));
                d2 = _mm256_add_pd(d2, _mm256_mul_pd(d, d));
            }
            __m128i j = _mm_loadu_si128((const __m128i*)(order + k));
            int left = k1 - k, m = _mm256_movemask_pd(_mm256_cmp_pd(d2, R2, _CMP_LT_OQ));
            m &= ~_mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(j, ME)));
            m &= tail[left < 4 ? left : 4];
            _mm_storeu_si128((__m128i*)(buf + n),
                             _mm_shuffle_epi8(j, _mm_loadu_si128((const __m128i*)sphbc_pack[m])));
            n += sphbc_pop[m];
        }
    }
    return n;
}
#else
static int sphbc_have_avx2(void) { return 0; }
static int64_t sphbc_gather_avx2(int dim, const double* q, double r2, int64_t me, const double* xs,
                                 int64_t nx, const int32_t* order, const int32_t* runs, int n_runs,
                                 int32_t* buf, int64_t n) { return -1; }   /* never called */
#endif
#endif
