/* gd_common.h - types and the one requantization rule shared by every gideon-deploy kernel.
 *
 * Plain C99, no allocation, no floating point. Copied verbatim into every build by
 * gideon-deploy's code generator; the Python specification is gideon_deploy/fixedpoint.py
 * and both are tested against the same values.
 *
 * Requantization ("double rounding", TFLite / CMSIS-NN default): a real multiplier
 * M = m * 2^(shift - 31) with m an int32 in [2^30, 2^31) is applied to an int32
 * accumulator as
 *     x    = acc * 2^max(shift, 0)                       (fits int32: checked in Python)
 *     high = SaturatingRoundingDoublingHighMul(x, m)     (round to nearest, ties to +inf)
 *     out  = RoundingDivideByPOT(high, max(-shift, 0))  (round half away from zero)
 */
#ifndef GD_COMMON_H
#define GD_COMMON_H

#include <stddef.h>
#include <stdint.h>

/* Helium (M-profile vector extension, integer): the kernels that have a vector path use it when
 * the compiler targets it (arm-none-eabi-gcc -mcpu=cortex-m55); every other build runs the scalar
 * C. Both give the same integers (the kernel tests run both: host and QEMU's Cortex-M55). */
#if defined(__ARM_FEATURE_MVE) && (__ARM_FEATURE_MVE & 1)
#include <arm_mve.h>
#define GD_HELIUM 1
#else
#define GD_HELIUM 0
#endif

#define GD_INT32_MIN (-2147483647 - 1)
#define GD_INT32_MAX 2147483647

/* (a * b * 2 + 2^31 rounding) / 2^32: the high half of the doubled product, rounded.
 * The product of two int32 fits int64 (|a*b| <= 2^62); only INT32_MIN * INT32_MIN would
 * not fit the int32 result, and it saturates. */
static inline int32_t gd_srdhm(int32_t a, int32_t b)
{
    int64_t ab, nudge, total;
    if (a == GD_INT32_MIN && b == GD_INT32_MIN) {
        return GD_INT32_MAX;
    }
    ab = (int64_t)a * (int64_t)b;
    nudge = (ab >= 0) ? ((int64_t)1 << 30) : (1 - ((int64_t)1 << 30));
    total = ab + nudge;
    /* C99 integer division truncates toward zero, exactly what the spec says;
     * a right shift would floor negative values instead. */
    return (int32_t)(total / ((int64_t)1 << 31));
}

/* x / 2^exponent rounded half away from zero, exponent in [0, 31].
 * Hazard: x >> exponent on a negative value is implementation-defined in C99; every
 * compiler we support (gcc, arm-none-eabi-gcc, clang) shifts arithmetically, and the
 * host tests check it. The mask is built in int64 so exponent 31 does not overflow. */
static inline int32_t gd_rounding_divide_by_pot(int32_t x, int32_t exponent)
{
    const int64_t mask = ((int64_t)1 << exponent) - 1;
    const int64_t remainder = (int64_t)x & mask;
    const int64_t threshold = (mask >> 1) + ((x < 0) ? 1 : 0);
    return (int32_t)(((int64_t)x >> exponent) + ((remainder > threshold) ? 1 : 0));
}

/* round(acc * m * 2^(shift - 31)), before the output offset and clamp.
 * acc * 2^left is formed by multiplication (a left shift of a negative value is
 * undefined behaviour in C99); Python's requantize raises when it would leave int32,
 * so every accumulator that reaches here fits. */
static inline int32_t gd_requantize(int32_t acc, int32_t m, int32_t shift)
{
    const int32_t left = (shift > 0) ? shift : 0;
    const int32_t right = (shift > 0) ? 0 : -shift;
    const int32_t x = (int32_t)((int64_t)acc * ((int64_t)1 << left));
    return gd_rounding_divide_by_pot(gd_srdhm(x, m), right);
}

/* acc * 2^left_shift (the headroom shift of small accumulators, see intparams.py), formed by
 * multiplication because shifting a negative value left is undefined in C99; Python's
 * requantize raises when the product would leave int32. */
static inline int32_t gd_shl(int32_t acc, int32_t left_shift)
{
    return (int32_t)((int64_t)acc * ((int64_t)1 << left_shift));
}

static inline int32_t gd_clamp(int32_t v, int32_t lo, int32_t hi)
{
    return (v < lo) ? lo : ((v > hi) ? hi : v);
}

static inline int8_t gd_sat_s8(int32_t v)
{
    return (int8_t)gd_clamp(v, -128, 127);
}

/* The taps [*lo, *hi) of a window axis (conv, pool) whose input position o*stride - pad + k*dilation
 * is in [0, size): the real taps of output position o (the others are padding). */
static inline void gd_window_taps(int32_t o, int32_t stride, int32_t pad, int32_t dilation, int32_t size, int32_t kernel,
                                  int32_t *lo, int32_t *hi)
{
    const int32_t start = o * stride - pad;  /* input position of tap 0 */
    int32_t a = 0, b = kernel;
    if (start < 0) {
        a = (-start + dilation - 1) / dilation;
    }
    if (start + (kernel - 1) * dilation >= size) {
        b = (size - 1 - start >= 0) ? (size - 1 - start) / dilation + 1 : 0;
    }
    *lo = a;
    *hi = (b > a) ? b : a;
}

/* floor(sqrt(n)) exactly, digit by digit: shifts, subtractions and compares only (no floating
 * point, no division; the same on every machine). */
static inline uint64_t gd_isqrt_u64(uint64_t n)
{
    uint64_t root = 0, bit = (uint64_t)1 << 62;
    while (bit > n) {
        bit >>= 2;
    }
    while (bit != 0) {
        if (n >= root + bit) {
            n -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    return root;
}

#if GD_HELIUM
/* The constants of one (multiplier, shift) for gd_requantize_x4, all scalars (they travel in core
 * registers: a kernel with three requantizations would otherwise run out of vector registers). */
typedef struct {
    int32_t m;          /* the multiplier */
    int32_t neg_right;  /* min(shift, 0): vrshl by it is the rounding right shift */
    int32_t fix;        /* 1 when shift < 0 (there is a right shift), else 0 */
    int32_t scale;      /* 2^max(shift, 0), times the caller's headroom shift 2^headroom */
} gd_requant_x4_t;

static inline gd_requant_x4_t gd_requant_x4(int32_t headroom, int32_t m, int32_t shift)
{
    gd_requant_x4_t r;
    r.m = m;
    r.neg_right = (shift < 0) ? shift : 0;
    r.fix = (shift < 0) ? 1 : 0;
    r.scale = (int32_t)1 << (headroom + (shift > 0 ? shift : 0));
    return r;
}

/* gd_requantize on four lanes whose left shift the caller applied (x = acc * r->scale):
 * SRDHM(x, m) is vqrdmulh (round half up, as gd_srdhm); RoundingDivideByPOT rounds half away
 * from zero and vrshl half up, so a negative value is decremented first where there is a right
 * shift: (v - 1 + 2^(e-1)) >> e is exactly the rounding half away from zero of v / 2^e for v < 0
 * (v > INT32_MIN: m < 2^31). The decrement is v + (v >> 31) * fix, one multiply-add. */
static inline int32x4_t gd_requantize_x4(int32x4_t x, const gd_requant_x4_t *r)
{
    int32x4_t v = vqrdmulhq_n_s32(x, r->m);
    v = vmlaq_n_s32(v, vshrq_n_s32(v, 31), r->fix);
    return vrshlq_n_s32(v, r->neg_right);
}
#endif

/* Number of significant bits of x (0 for 0). */
static inline int32_t gd_bit_length_u32(uint32_t x)
{
#if defined(__GNUC__)
    return (x == 0u) ? 0 : 32 - (int32_t)__builtin_clz(x);
#else
    int32_t b = 0;
    while (x != 0u) {
        x >>= 1;
        ++b;
    }
    return b;
#endif
}

/* floor(sqrt(n)) exactly for a 32-bit n: Newton's iteration on integers from 2^ceil(bits/2) >= sqrt(n),
 * which decreases to floor(sqrt(n)) and stops there (32-bit divisions, about five steps). */
static inline uint32_t gd_isqrt_u32(uint32_t n)
{
    uint32_t x, y;
    if (n < 2u) {
        return n;
    }
    x = 1u << ((gd_bit_length_u32(n) + 1) / 2);   /* <= 2^16, so x + n / x < 2^17 */
    for (;;) {
        y = (x + n / x) >> 1;
        if (y >= x) {
            return x;
        }
        x = y;
    }
}

/* The per-vector reciprocal of softmax and L2 norm (intparams/contract.py, recip): for
 * 1 <= r < 2^32, m = floor(inv_norm 2^16 / d16) with d16 the top 16 bits of r, in (2^29, 2^31),
 * by two 32-bit divisions (no 64-bit division helper); shift = min(recip_shift - bitlen(r), 23). */
static inline void gd_reciprocal(uint32_t r, int32_t inv_norm, int32_t recip_shift, int32_t *m, int32_t *shift)
{
    const int32_t b = gd_bit_length_u32(r);
    const uint32_t d16 = (b > 16) ? (r >> (b - 16)) : (r << (16 - b));
    const uint32_t q1 = (uint32_t)inv_norm / d16;            /* < 2^15 */
    const uint32_t rem = (uint32_t)inv_norm - q1 * d16;      /* < d16 < 2^16 */
    *m = (int32_t)((q1 << 16) | ((rem << 16) / d16));
    *shift = (recip_shift - b < 23) ? (recip_shift - b) : 23;
}

#endif /* GD_COMMON_H */
