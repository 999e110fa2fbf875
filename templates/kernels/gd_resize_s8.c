/* gd_resize_s8.c - int8 Resize of H and W (NHWC), indices and weights computed in Python.
 *
 * linear: v = x + input_offset at the four neighbours; with wx1 = weight1_w[ox],
 *   wx0 = 2^weight_bits - wx1 (likewise y), acc = (v00 wx0 + v01 wx1) wy0 + (v10 wx0 + v11 wx1) wy1
 *   exactly (|acc| <= 255 * 2^20 < 2^28, no intermediate rounding), then
 *   y = clamp(requantize(acc << left_shift, multiplier, shift) + output_offset).
 * nearest: y = requant(x[index0_h[oy], index0_w[ox]]).
 * The innermost loop runs along the channels, contiguous in NHWC.
 */
#include "gd_kernels.h"

void gd_resize_linear_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t one = (int32_t)1 << p->weight_bits;
    const size_t in_row = (size_t)p->in_w * (size_t)p->channels;
    int32_t c, oy, ox;
    for (oy = 0; oy < p->out_h; ++oy) {
        const int8_t *r0 = input + (size_t)p->index0_h[oy] * in_row;
        const int8_t *r1 = input + (size_t)p->index1_h[oy] * in_row;
        const int32_t wy1 = p->weight1_h[oy], wy0 = one - wy1;
        for (ox = 0; ox < p->out_w; ++ox) {
            const size_t i0 = (size_t)p->index0_w[ox] * (size_t)p->channels;
            const size_t i1 = (size_t)p->index1_w[ox] * (size_t)p->channels;
            const int32_t wx1 = p->weight1_w[ox], wx0 = one - wx1;
            int8_t *out = output + ((size_t)oy * (size_t)p->out_w + (size_t)ox) * (size_t)p->channels;
#if GD_HELIUM
            {   /* four channels per vector: the same exact products, then gd_requantize_x4 */
                const int32_t off = p->input_offset, offset = p->output_offset, n = p->channels;
                const gd_requant_x4_t r = gd_requant_x4(p->left_shift, p->multiplier, p->shift);
                const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
                for (c = 0; c < n; c += 4) {
                    const mve_pred16_t pr = vctp32q((uint32_t)(n - c));
                    const int32x4_t top = vmlaq_n_s32(vmulq_n_s32(vaddq_n_s32(vldrbq_z_s32(r0 + i0 + c, pr), off), wx0),
                                                      vaddq_n_s32(vldrbq_z_s32(r0 + i1 + c, pr), off), wx1);
                    const int32x4_t bottom = vmlaq_n_s32(vmulq_n_s32(vaddq_n_s32(vldrbq_z_s32(r1 + i0 + c, pr), off), wx0),
                                                         vaddq_n_s32(vldrbq_z_s32(r1 + i1 + c, pr), off), wx1);
                    const int32x4_t acc = vmlaq_n_s32(vmulq_n_s32(top, wy0), bottom, wy1);
                    const int32x4_t y = gd_requantize_x4(vmulq_n_s32(acc, r.scale), &r);
                    vstrbq_p_s32(out + c, vminq_s32(vmaxq_s32(vaddq_n_s32(y, offset), lo), hi), pr);
                }
                continue;
            }
#endif
            for (c = 0; c < p->channels; ++c) {
                const int32_t top = ((int32_t)r0[i0 + (size_t)c] + p->input_offset) * wx0 +
                                    ((int32_t)r0[i1 + (size_t)c] + p->input_offset) * wx1;
                const int32_t bottom = ((int32_t)r1[i0 + (size_t)c] + p->input_offset) * wx0 +
                                       ((int32_t)r1[i1 + (size_t)c] + p->input_offset) * wx1;
                const int32_t acc = top * wy0 + bottom * wy1;
                const int32_t y = gd_requantize(gd_shl(acc, p->left_shift), p->multiplier, p->shift) + p->output_offset;
                out[c] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
            }
        }
    }
}

void gd_resize_nearest_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t oy, ox;
    for (oy = 0; oy < p->out_h; ++oy) {
        for (ox = 0; ox < p->out_w; ++ox) {
            const int8_t *x = input + ((size_t)p->index0_h[oy] * (size_t)p->in_w + (size_t)p->index0_w[ox]) * (size_t)p->channels;
            gd_requant_s8(p->requant, x, output + ((size_t)oy * (size_t)p->out_w + (size_t)ox) * (size_t)p->channels,
                          p->channels);   /* a copy of the pixel's channels when no rescale */
        }
    }
}
