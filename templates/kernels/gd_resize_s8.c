/* gd_resize_s8.c - int8 Resize of H and W (NCHW), indices and weights computed in Python.
 *
 * linear: v = x + input_offset at the four neighbours; with wx1 = weight1_w[ox],
 *   wx0 = 2^weight_bits - wx1 (likewise y), acc = (v00 wx0 + v01 wx1) wy0 + (v10 wx0 + v11 wx1) wy1
 *   exactly (|acc| <= 255 * 2^20 < 2^28, no intermediate rounding), then
 *   y = clamp(requantize(acc << left_shift, multiplier, shift) + output_offset).
 * nearest: y = requant(x[index0_h[oy], index0_w[ox]]).
 */
#include "gd_kernels.h"

void gd_resize_linear_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t one = (int32_t)1 << p->weight_bits;
    int32_t c, oy, ox;
    for (c = 0; c < p->channels; ++c) {
        const int8_t *x = input + (size_t)c * (size_t)p->in_h * (size_t)p->in_w;
        for (oy = 0; oy < p->out_h; ++oy) {
            const int8_t *r0 = x + (size_t)p->index0_h[oy] * (size_t)p->in_w;
            const int8_t *r1 = x + (size_t)p->index1_h[oy] * (size_t)p->in_w;
            const int32_t wy1 = p->weight1_h[oy], wy0 = one - wy1;
            for (ox = 0; ox < p->out_w; ++ox) {
                const int32_t i0 = p->index0_w[ox], i1 = p->index1_w[ox];
                const int32_t wx1 = p->weight1_w[ox], wx0 = one - wx1;
                const int32_t top = ((int32_t)r0[i0] + p->input_offset) * wx0 + ((int32_t)r0[i1] + p->input_offset) * wx1;
                const int32_t bottom = ((int32_t)r1[i0] + p->input_offset) * wx0 + ((int32_t)r1[i1] + p->input_offset) * wx1;
                const int32_t acc = top * wy0 + bottom * wy1;
                const int32_t y = gd_requantize(gd_shl(acc, p->left_shift), p->multiplier, p->shift) + p->output_offset;
                output[((size_t)c * (size_t)p->out_h + (size_t)oy) * (size_t)p->out_w + (size_t)ox] =
                    (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
            }
        }
    }
}

void gd_resize_nearest_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t c, oy, ox;
    for (c = 0; c < p->channels; ++c) {
        const int8_t *x = input + (size_t)c * (size_t)p->in_h * (size_t)p->in_w;
        for (oy = 0; oy < p->out_h; ++oy) {
            for (ox = 0; ox < p->out_w; ++ox) {
                const int32_t v = gd_requant_one(p->requant, x[(size_t)p->index0_h[oy] * (size_t)p->in_w + (size_t)p->index0_w[ox]]);
                output[((size_t)c * (size_t)p->out_h + (size_t)oy) * (size_t)p->out_w + (size_t)ox] = (int8_t)v;
            }
        }
    }
}
