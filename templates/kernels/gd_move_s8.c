/* gd_move_s8.c - int8 data movement and table lookups: nothing here does arithmetic on
 * values except gd_lut_s8 (a 256-entry table computed in Python) and gd_requant_copy_s8
 * (a rescale with the common requantization rule).
 */
#include "gd_kernels.h"

/* y[i] = table[x[i] + 128]: Sigmoid and other monotone int8 -> int8 functions. The table is
 * built by the quantizer from the exact real function; C only indexes it. */
void gd_lut_s8(const gd_lut_params_t *p, const int8_t *input, int8_t *output, int32_t count)
{
    int32_t i;
    for (i = 0; i < count; ++i) {
        output[i] = p->table[(int32_t)input[i] + 128];
    }
}

/* y = clamp(requantize(x + input_offset, m, shift) + output_offset): a change of
 * quantization (Concat inputs with foreign qparams, standalone rescale). With identical
 * qparams Python binds a plain copy instead. */
void gd_requant_copy_s8(const gd_requant_params_t *p, const int8_t *input, int8_t *output,
                        int32_t count)
{
    int32_t i;
    for (i = 0; i < count; ++i) {
        const int32_t v = gd_requantize((int32_t)input[i] + p->input_offset, p->multiplier, p->shift);
        output[i] = (int8_t)gd_clamp(v + p->output_offset, p->act_min, p->act_max);
    }
}

void gd_copy_s8(const int8_t *input, int8_t *output, int32_t count)
{
    int32_t i;
    for (i = 0; i < count; ++i) {
        output[i] = input[i];
    }
}

/* A 4-D strided gather: y[n, c, h, w] = x[start + n*step0, ...] (Slice with steps, Gather
 * of one index along an axis, Transpose-free Reshape of a view). Offsets are in elements
 * of the input; strides may be negative for a reversing Slice. */
void gd_gather4d_s8(const gd_gather4d_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t a, b, c, d;
    size_t o = 0;
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                const int32_t base = p->start + a * p->in_strides[0] + b * p->in_strides[1] + c * p->in_strides[2];
                for (d = 0; d < p->out_shape[3]; ++d) {
                    output[o++] = input[base + d * p->in_strides[3]];
                }
            }
        }
    }
}

/* ONNX DepthToSpace on one image, x: [C*b*b, H, W] -> y: [C, H*b, W*b].
 * DCR (ONNX default): x channel = (by * b + bx) * C + c; CRD: x channel = (c * b + by) * b + bx. */
void gd_depth_to_space_s8(const gd_depth_to_space_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t b = p->blocksize;
    const int32_t out_h = p->in_h * b, out_w = p->in_w * b;
    int32_t c, y, x;
    for (c = 0; c < p->out_c; ++c) {
        for (y = 0; y < out_h; ++y) {
            for (x = 0; x < out_w; ++x) {
                const int32_t by = y % b, bx = x % b;
                const int32_t ic = p->crd ? ((c * b + by) * b + bx) : ((by * b + bx) * p->out_c + c);
                output[((size_t)c * (size_t)out_h + (size_t)y) * (size_t)out_w + (size_t)x] =
                    input[((size_t)ic * (size_t)p->in_h + (size_t)(y / b)) * (size_t)p->in_w + (size_t)(x / b)];
            }
        }
    }
}
