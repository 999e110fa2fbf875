/* gd_elementwise_s8.c - int8 Add / Sub / Mul / Min / Max with 4-D broadcasting (TFLite reference
 * style), over the stored order of the output (out_shape, NHWC for 4-D tensors) with per-input
 * element strides (0 along a broadcast dimension).
 *
 * Add/Sub: a_i = requantize((x_i + input_i_offset) * 2^left_shift, input_i_multiplier,
 * input_i_shift); raw = a_1 +/- a_2; y = clamp(requantize(raw, output_multiplier,
 * output_shift) + output_offset). Hazard: |x + offset| <= 255 and left_shift = 20 give
 * |.| < 2^28, and M_i <= 1/2 keeps |a_i| < 2^27, so raw fits int32.
 * Mul: acc = (x_1 + input1_offset) * (x_2 + input2_offset), |acc| <= 255^2, shifted left by
 * left_shift before requantize. Min/Max: both operands requantized to the output grid.
 */
#include "gd_kernels.h"

static size_t offset_of(const int32_t *strides, int32_t a, int32_t b, int32_t c, int32_t d)
{
    return (size_t)(a * strides[0] + b * strides[1] + c * strides[2] + d * strides[3]);
}

#if GD_HELIUM
static inline int32x4_t add_lanes(int32x4_t v1, int32x4_t v2, const gd_requant_x4_t *r1, const gd_requant_x4_t *r2,
                                  const gd_requant_x4_t *ro, int32_t sign, int32_t offset, int32x4_t lo, int32x4_t hi)
{
    const int32x4_t a1 = gd_requantize_x4(v1, r1);
    const int32x4_t y = gd_requantize_x4(vmlaq_n_s32(a1, gd_requantize_x4(v2, r2), sign), ro);   /* a1 +/- a2 */
    return vminq_s32(vmaxq_s32(vaddq_n_s32(y, offset), lo), hi);
}
#endif

/* count elements of two operands of the output's shape (no broadcasting), contiguous. */
void gd_add_flat_s8(const gd_add_params_t *p, const int8_t *x1, const int8_t *x2, int8_t *output, int32_t count)
{
    int32_t i = 0;
#if GD_HELIUM
    /* (x + offset) << left_shift as one multiply-add onto the constant offset << left_shift; the
       output requantize has no left shift (Python keeps output_shift <= 0 for Add) */
    const gd_requant_x4_t r1 = gd_requant_x4(p->left_shift, p->input1_multiplier, p->input1_shift);
    const gd_requant_x4_t r2 = gd_requant_x4(p->left_shift, p->input2_multiplier, p->input2_shift);
    const gd_requant_x4_t ro = gd_requant_x4(0, p->output_multiplier, p->output_shift);
    const int32x4_t b1 = vdupq_n_s32(p->input1_offset * r1.scale), b2 = vdupq_n_s32(p->input2_offset * r2.scale);
    const int32_t offset = p->output_offset, sign = p->subtract ? -1 : 1;
    const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
    if (ro.scale != 1) {   /* an output left shift: the scalar code */
        for (; i < count; ++i) {
            output[i] = gd_add_one(p, x1[i], x2[i]);
        }
        return;
    }
    for (; i + 4 <= count; i += 4) {
        const int32x4_t v1 = vmlaq_n_s32(b1, vldrbq_s32(x1 + i), r1.scale);
        const int32x4_t v2 = vmlaq_n_s32(b2, vldrbq_s32(x2 + i), r2.scale);
        vstrbq_s32(output + i, add_lanes(v1, v2, &r1, &r2, &ro, sign, offset, lo, hi));
    }
    if (i < count) {
        const mve_pred16_t pr = vctp32q((uint32_t)(count - i));
        const int32x4_t v1 = vmlaq_n_s32(b1, vldrbq_z_s32(x1 + i, pr), r1.scale);
        const int32x4_t v2 = vmlaq_n_s32(b2, vldrbq_z_s32(x2 + i, pr), r2.scale);
        vstrbq_p_s32(output + i, add_lanes(v1, v2, &r1, &r2, &ro, sign, offset, lo, hi), pr);
    }
#else
    for (; i < count; ++i) {
        output[i] = gd_add_one(p, x1[i], x2[i]);
    }
#endif
}

/* The strides of an operand that is the output's shape, stored contiguously (dimensions of size
 * 1 may have any stride). */
static int dense(const int32_t *shape, const int32_t *strides)
{
    int32_t k, step = 1;
    for (k = 3; k >= 0; --k) {
        if (shape[k] != 1 && strides[k] != step) {
            return 0;
        }
        step *= shape[k];
    }
    return 1;
}

void gd_add_s8(const gd_add_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t a, b, c, d;
    size_t o = 0;
    if (dense(p->out_shape, p->input1_strides) && dense(p->out_shape, p->input2_strides)) {
        gd_add_flat_s8(p, x1, x2, output, p->out_shape[0] * p->out_shape[1] * p->out_shape[2] * p->out_shape[3]);
        return;
    }
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                for (d = 0; d < p->out_shape[3]; ++d) {
                    output[o++] = gd_add_one(p, x1[offset_of(p->input1_strides, a, b, c, d)],
                                          x2[offset_of(p->input2_strides, a, b, c, d)]);
                }
            }
        }
    }
}

/* Mul of two contiguous operands of the output's shape. */
static void mul_flat(const gd_mul_params_t *p, const int8_t *x1, const int8_t *x2, int8_t *output, int32_t count)
{
    int32_t i = 0;
#if GD_HELIUM
    const gd_requant_x4_t r = gd_requant_x4(p->left_shift, p->output_multiplier, p->output_shift);
    const int32_t o1 = p->input1_offset, o2 = p->input2_offset, offset = p->output_offset;
    const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
    for (; i + 4 <= count; i += 4) {
        const int32x4_t acc = vmulq_s32(vaddq_n_s32(vldrbq_s32(x1 + i), o1), vaddq_n_s32(vldrbq_s32(x2 + i), o2));
        const int32x4_t y = gd_requantize_x4(vmulq_n_s32(acc, r.scale), &r);
        vstrbq_s32(output + i, vminq_s32(vmaxq_s32(vaddq_n_s32(y, offset), lo), hi));
    }
    if (i < count) {
        const mve_pred16_t pr = vctp32q((uint32_t)(count - i));
        const int32x4_t acc = vmulq_s32(vaddq_n_s32(vldrbq_z_s32(x1 + i, pr), o1), vaddq_n_s32(vldrbq_z_s32(x2 + i, pr), o2));
        const int32x4_t y = gd_requantize_x4(vmulq_n_s32(acc, r.scale), &r);
        vstrbq_p_s32(output + i, vminq_s32(vmaxq_s32(vaddq_n_s32(y, offset), lo), hi), pr);
    }
#else
    for (; i < count; ++i) {
        const int32_t acc = ((int32_t)x1[i] + p->input1_offset) * ((int32_t)x2[i] + p->input2_offset);
        const int32_t y = gd_requantize(gd_shl(acc, p->left_shift), p->output_multiplier, p->output_shift) + p->output_offset;
        output[i] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
    }
#endif
}

void gd_mul_s8(const gd_mul_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t a, b, c, d;
    size_t o = 0;
    if (dense(p->out_shape, p->input1_strides) && dense(p->out_shape, p->input2_strides)) {
        mul_flat(p, x1, x2, output, p->out_shape[0] * p->out_shape[1] * p->out_shape[2] * p->out_shape[3]);
        return;
    }
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                for (d = 0; d < p->out_shape[3]; ++d) {
                    const int32_t acc = ((int32_t)x1[offset_of(p->input1_strides, a, b, c, d)] + p->input1_offset) *
                                        ((int32_t)x2[offset_of(p->input2_strides, a, b, c, d)] + p->input2_offset);
                    const int32_t y = gd_requantize(gd_shl(acc, p->left_shift), p->output_multiplier, p->output_shift) + p->output_offset;
                    output[o++] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
                }
            }
        }
    }
}

/* Min/Max of two contiguous operands of the output's shape that need no rescale: 16 lanes. */
static int minmax_flat(const gd_minmax_params_t *p, const int8_t *x1, const int8_t *x2, int8_t *output, int32_t count)
{
#if GD_HELIUM
    int32_t i;
    if (!((p->input1 == NULL || p->input1->identity) && (p->input2 == NULL || p->input2->identity))) {
        return 0;
    }
    for (i = 0; i + 16 <= count; i += 16) {
        const int8x16_t a = vld1q_s8(x1 + i), b = vld1q_s8(x2 + i);
        vst1q_s8(output + i, p->is_max ? vmaxq_s8(a, b) : vminq_s8(a, b));
    }
    if (i < count) {
        const mve_pred16_t pr = vctp8q((uint32_t)(count - i));
        const int8x16_t a = vldrbq_z_s8(x1 + i, pr), b = vldrbq_z_s8(x2 + i, pr);
        vstrbq_p_s8(output + i, p->is_max ? vmaxq_s8(a, b) : vminq_s8(a, b), pr);
    }
    return 1;
#else
    (void)p;
    (void)x1;
    (void)x2;
    (void)output;
    (void)count;
    return 0;
#endif
}

void gd_minmax_s8(const gd_minmax_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t a, b, c, d;
    size_t o = 0;
    if (dense(p->out_shape, p->input1_strides) && dense(p->out_shape, p->input2_strides) &&
        minmax_flat(p, x1, x2, output, p->out_shape[0] * p->out_shape[1] * p->out_shape[2] * p->out_shape[3])) {
        return;
    }
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                for (d = 0; d < p->out_shape[3]; ++d) {
                    const int32_t v1 = gd_requant_one(p->input1, x1[offset_of(p->input1_strides, a, b, c, d)]);
                    const int32_t v2 = gd_requant_one(p->input2, x2[offset_of(p->input2_strides, a, b, c, d)]);
                    output[o++] = (int8_t)(p->is_max ? (v1 > v2 ? v1 : v2) : (v1 < v2 ? v1 : v2));
                }
            }
        }
    }
}
