/* gd_norm_s8.c - int8 Softmax and L2 normalisation along one axis, integer only, no 64-bit division.
 *
 * Both run over (outer, axis, inner) with element (o, a, i) at (o * axis_size + a) * inner + i.
 * softmax: d = max - x in [0, 255]; e = exp_table[d] (int32, N * 2^exp_bits < 2^31 so the sum
 *   fits); one reciprocal of the sum per vector (gd_reciprocal: two 32-bit divisions), then
 *   y = clamp(output_offset + requantize(e, m, shift)) (shift <= 0, e >= 0).
 * L2: v = x + input_offset; ss = sum v^2 (int32: |v| <= 255, axis_size < 2^15); ss_n = ss << 2t in
 *   [2^30, 2^32); r = max(isqrt32(ss_n) << (norm_frac_bits - t), min_norm); one reciprocal of r;
 *   y = clamp(output_offset + sign(v) requantize(|v|, m, shift)).
 * The specification is intparams/contract.py (interp/_kernels.py softmax, l2norm). A contiguous
 * vector (stride 1, the channel axis of NHWC) takes the Helium path on a Cortex-M55: the same
 * integers (vqrdmulh is the SRDHM of gd_requantize and vrshl its rounding shift for values >= 0,
 * which is why the L2 norm works on |v|).
 */
#include "gd_kernels.h"

#if GD_HELIUM
/* Every loop below runs whole vectors unpredicated and the tail (n % lanes) once with a
 * predicate; the params are copied to locals first (an int8_t store may alias them, so the
 * compiler would reload them in every iteration). */

/* y for four lanes of exp values e: clamp(offset + rshift(SRDHM(e, m))). */
static inline int32x4_t softmax_lanes(int32x4_t e, int32_t m, int32x4_t vsh, int32_t offset, int32x4_t lo, int32x4_t hi)
{
    return vminq_s32(vmaxq_s32(vaddq_n_s32(vrshlq_s32(vqrdmulhq_n_s32(e, m), vsh), offset), lo), hi);
}

static void softmax_helium(const gd_softmax_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t n = p->axis_size, offset = p->output_offset;
    const int32_t *table = p->exp_table;
    const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
    int8x16_t vmax = vdupq_n_s8(-128);
    int32x4_t vm, vsh;
    int32_t i, sum = 0, m, shift;
    mve_pred16_t pr;
    for (i = 0; i + 16 <= n; i += 16) {
        vmax = vmaxq_s8(vmax, vld1q_s8(input + i));
    }
    if (i < n) {
        pr = vctp8q((uint32_t)(n - i));
        vmax = vmaxq_m_s8(vmax, vmax, vldrbq_z_s8(input + i, pr), pr);
    }
    vm = vdupq_n_s32(vmaxvq_s8(-128, vmax));
    for (i = 0; i + 4 <= n; i += 4) {
        const uint32x4_t d = vreinterpretq_u32_s32(vsubq_s32(vm, vldrbq_s32(input + i)));
        sum = vaddvaq_s32(sum, vldrwq_gather_shifted_offset_s32(table, d));
    }
    if (i < n) {
        pr = vctp32q((uint32_t)(n - i));
        {
            const uint32x4_t d = vreinterpretq_u32_s32(vsubq_s32(vm, vldrbq_z_s32(input + i, pr)));
            sum = vaddvaq_s32(sum, vldrwq_gather_shifted_offset_z_s32(table, d, pr));
        }
    }
    gd_reciprocal((uint32_t)sum, p->inv_norm, p->recip_shift, &m, &shift);
    vsh = vdupq_n_s32(shift);
    for (i = 0; i + 4 <= n; i += 4) {
        const uint32x4_t d = vreinterpretq_u32_s32(vsubq_s32(vm, vldrbq_s32(input + i)));
        vstrbq_s32(output + i, softmax_lanes(vldrwq_gather_shifted_offset_s32(table, d), m, vsh, offset, lo, hi));
    }
    if (i < n) {
        pr = vctp32q((uint32_t)(n - i));
        {
            const uint32x4_t d = vreinterpretq_u32_s32(vsubq_s32(vm, vldrbq_z_s32(input + i, pr)));
            vstrbq_p_s32(output + i, softmax_lanes(vldrwq_gather_shifted_offset_z_s32(table, d, pr), m, vsh, offset, lo, hi),
                         pr);
        }
    }
}

/* y for four lanes of v = x + input_offset: clamp(offset + sign(v) rshift(SRDHM(|v| << left, m))). */
static inline int32x4_t l2norm_lanes(int32x4_t v, int32x4_t vleft, int32_t m, int32x4_t vright, int32_t offset,
                                     int32x4_t lo, int32x4_t hi)
{
    int32x4_t q = vrshlq_s32(vqrdmulhq_n_s32(vshlq_s32(vabsq_s32(v), vleft), m), vright);
    q = vnegq_m_s32(q, q, vcmpltq_n_s32(v, 0));
    return vminq_s32(vmaxq_s32(vaddq_n_s32(q, offset), lo), hi);
}

static void l2norm_helium(const gd_l2norm_params_t *p, uint32_t r, const int8_t *input, int8_t *output)
{
    const int32_t n = p->axis_size, in_offset = p->input_offset, offset = p->output_offset;
    const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
    int32x4_t vleft, vright;
    int32_t i, m, shift;
    gd_reciprocal(r, p->inv_norm, p->recip_shift, &m, &shift);
    vleft = vdupq_n_s32(shift > 0 ? shift : 0);
    vright = vdupq_n_s32(shift < 0 ? shift : 0);
    for (i = 0; i + 4 <= n; i += 4) {
        const int32x4_t v = vaddq_n_s32(vldrbq_s32(input + i), in_offset);
        vstrbq_s32(output + i, l2norm_lanes(v, vleft, m, vright, offset, lo, hi));
    }
    if (i < n) {
        const mve_pred16_t pr = vctp32q((uint32_t)(n - i));
        const int32x4_t v = vaddq_n_s32(vldrbq_z_s32(input + i, pr), in_offset);
        vstrbq_p_s32(output + i, l2norm_lanes(v, vleft, m, vright, offset, lo, hi), pr);
    }
}

static int32_t sum_squares_helium(const int8_t *input, int32_t n, int32_t offset)
{
    int32_t i, ss = 0;
    for (i = 0; i + 8 <= n; i += 8) {
        const int16x8_t v = vaddq_n_s16(vldrbq_s16(input + i), (int16_t)offset);
        ss = vmladavaq_s16(ss, v, v);
    }
    if (i < n) {
        const mve_pred16_t pr = vctp16q((uint32_t)(n - i));
        const int16x8_t v = vaddq_n_s16(vldrbq_z_s16(input + i, pr), (int16_t)offset);
        ss = vmladavaq_p_s16(ss, v, v, pr);
    }
    return ss;
}
#endif

/* One softmax vector: axis_size values at input[a * in_stride], results at output[a * out_stride]. */
void gd_softmax_vector_s8(const gd_softmax_params_t *p, const int8_t *input, size_t in_stride, int8_t *output,
                          size_t out_stride)
{
    int32_t a, max = -128, sum = 0, m, shift;
#if GD_HELIUM
    if (in_stride == 1 && out_stride == 1) {
        softmax_helium(p, input, output);
        return;
    }
#endif
    for (a = 0; a < p->axis_size; ++a) {
        const int32_t v = input[(size_t)a * in_stride];
        max = (v > max) ? v : max;
    }
    for (a = 0; a < p->axis_size; ++a) {
        sum += p->exp_table[max - (int32_t)input[(size_t)a * in_stride]];
    }
    gd_reciprocal((uint32_t)sum, p->inv_norm, p->recip_shift, &m, &shift);
    for (a = 0; a < p->axis_size; ++a) {
        const int32_t q = gd_requantize(p->exp_table[max - (int32_t)input[(size_t)a * in_stride]], m, shift);
        output[(size_t)a * out_stride] = (int8_t)gd_clamp(q + p->output_offset, p->activation_min, p->activation_max);
    }
}

void gd_softmax_s8(const gd_softmax_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t o, i;
    for (o = 0; o < p->outer; ++o) {
        for (i = 0; i < p->inner; ++i) {
            const size_t base = (size_t)o * (size_t)p->axis_size * (size_t)p->inner + (size_t)i;
            gd_softmax_vector_s8(p, input + base, (size_t)p->inner, output + base, (size_t)p->inner);
        }
    }
}

/* r = max(isqrt(ss << 2t) << (norm_frac_bits - t), min_norm), ss << 2t in [2^30, 2^32). */
static uint32_t l2_root(const gd_l2norm_params_t *p, int32_t ss)
{
    uint32_t r = 0u;
    if (ss > 0) {
        const int32_t t = (32 - gd_bit_length_u32((uint32_t)ss)) / 2;
        r = gd_isqrt_u32((uint32_t)ss << (2 * t)) << (p->norm_frac_bits - t);
    }
    return (r < (uint32_t)p->min_norm) ? (uint32_t)p->min_norm : r;
}

/* One L2-normalised vector: axis_size values at input[a * in_stride]. */
void gd_l2norm_vector_s8(const gd_l2norm_params_t *p, const int8_t *input, size_t in_stride, int8_t *output,
                         size_t out_stride)
{
    int32_t a, ss = 0, m, shift;
#if GD_HELIUM
    if (in_stride == 1 && out_stride == 1) {
        l2norm_helium(p, l2_root(p, sum_squares_helium(input, p->axis_size, p->input_offset)), input, output);
        return;
    }
#endif
    for (a = 0; a < p->axis_size; ++a) {
        const int32_t v = (int32_t)input[(size_t)a * in_stride] + p->input_offset;
        ss += v * v;
    }
    gd_reciprocal(l2_root(p, ss), p->inv_norm, p->recip_shift, &m, &shift);
    for (a = 0; a < p->axis_size; ++a) {
        const int32_t v = (int32_t)input[(size_t)a * in_stride] + p->input_offset;
        const int32_t q = gd_requantize(v < 0 ? -v : v, m, shift);
        output[(size_t)a * out_stride] =
            (int8_t)gd_clamp((v < 0 ? -q : q) + p->output_offset, p->activation_min, p->activation_max);
    }
}

void gd_l2norm_s8(const gd_l2norm_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t o, i;
    for (o = 0; o < p->outer; ++o) {
        for (i = 0; i < p->inner; ++i) {
            const size_t base = (size_t)o * (size_t)p->axis_size * (size_t)p->inner + (size_t)i;
            gd_l2norm_vector_s8(p, input + base, (size_t)p->inner, output + base, (size_t)p->inner);
        }
    }
}
