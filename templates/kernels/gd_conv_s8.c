/* gd_conv_s8.c - int8 2-D convolution, NCHW, grouped (depthwise when groups == in_c).
 *
 * Reference semantics (gideon_deploy/interp/int8.py, op Conv):
 *   acc[oc, oy, ox] = bias[oc] + sum_{ic, ky, kx} (x[ic, iy, ix] + input_offset) * w[oc, ic, ky, kx]
 *   iy = oy * stride_h - pad_top + ky * dilation_h, ix likewise; taps outside the input are
 *   skipped (padding with the input zero point contributes exactly 0)
 *   y = clamp(gd_requantize(acc, output_multiplier[oc], output_shift[oc]) + output_offset,
 *             activation_min, activation_max)
 * Weights are symmetric (zero point 0), OIHW as in ONNX. Only output rows
 * band->row_begin .. row_end - 1 are computed, and rows are addressed modulo band->in_rows /
 * out_rows: the same call runs on a whole tensor (rows = height) or on the rolling line
 * buffers of a tiled segment.
 */
#include "gd_kernels.h"

#define GD_CONV_CHUNK 128 /* output columns accumulated at once (int32 scratch on the stack) */

/* Output columns [lo, hi) of [0, out_w) whose input column ox*stride - pad + k*dilation is in [0, size). */
static void valid_columns(int32_t k, int32_t stride, int32_t pad, int32_t dilation, int32_t size, int32_t out_w,
                          int32_t *lo, int32_t *hi)
{
    const int32_t off = k * dilation - pad;  /* ix = ox * stride + off */
    int32_t a = (off >= 0) ? 0 : (-off + stride - 1) / stride;
    int32_t b = (size - 1 - off >= 0) ? (size - 1 - off) / stride + 1 : 0;
    *lo = a;
    *hi = (b < out_w) ? b : out_w;
    if (*hi < *lo) {
        *hi = *lo;
    }
}

/* The loop nest: for each output channel and row, the accumulators of a chunk of output columns
 * start at the bias and collect (x + input_offset) * w over input channels and taps; the
 * innermost loop runs along the columns, contiguous in memory for stride 1. Taps outside the
 * input are skipped: ONNX pads Conv with the input zero point, which contributes
 * (zp + input_offset) * w = 0.
 * Hazard: the int32 accumulator. |x + offset| <= 255 and |w| <= 127; derive_params proved
 * sum |w| * 255 + |bias| < 2^31 for this layer before any C was generated, so no partial sum
 * overflows, and integer sums do not depend on their order. */
void gd_conv_s8(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const int32_t in_c_per_group = p->in_c / p->groups;
    const int32_t out_c_per_group = p->out_c / p->groups;
    const size_t plane = (size_t)band->in_rows * (size_t)p->in_w;
    int32_t acc[GD_CONV_CHUNK];
    int32_t oc, oy, c0, ic, ky, kx, ox;
    for (oc = 0; oc < p->out_c; ++oc) {
        const int32_t group = oc / out_c_per_group;
        const int8_t *w_oc = p->weights + (size_t)oc * (size_t)(in_c_per_group * p->kernel_h * p->kernel_w);
        const int8_t *in_g = input + (size_t)(group * in_c_per_group) * plane;
        for (oy = band->row_begin; oy < band->row_end; ++oy) {
            int8_t *out_row = output + ((size_t)oc * (size_t)band->out_rows + (size_t)(oy % band->out_rows)) * (size_t)p->out_w;
            for (c0 = 0; c0 < p->out_w; c0 += GD_CONV_CHUNK) {
                const int32_t c1 = (c0 + GD_CONV_CHUNK < p->out_w) ? c0 + GD_CONV_CHUNK : p->out_w;
                for (ox = c0; ox < c1; ++ox) {
                    acc[ox - c0] = p->bias[oc];
                }
                for (ky = 0; ky < p->kernel_h; ++ky) {
                    const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                    if (iy < 0 || iy >= p->in_h) {
                        continue;
                    }
                    for (kx = 0; kx < p->kernel_w; ++kx) {
                        const int32_t off = kx * p->dilation_w - p->pad_left;
                        int32_t lo, hi;
                        valid_columns(kx, p->stride_w, p->pad_left, p->dilation_w, p->in_w, p->out_w, &lo, &hi);
                        lo = (lo > c0) ? lo : c0;
                        hi = (hi < c1) ? hi : c1;
                        for (ic = 0; ic < in_c_per_group; ++ic) {
                            const int8_t *row = in_g + (size_t)ic * plane + (size_t)(iy % band->in_rows) * (size_t)p->in_w;
                            const int32_t w = w_oc[(ic * p->kernel_h + ky) * p->kernel_w + kx];
                            for (ox = lo; ox < hi; ++ox) {
                                acc[ox - c0] += ((int32_t)row[ox * p->stride_w + off] + p->input_offset) * w;
                            }
                        }
                    }
                }
                for (ox = c0; ox < c1; ++ox) {
                    const int32_t y = gd_requantize(acc[ox - c0], p->output_multiplier[oc], p->output_shift[oc]) + p->output_offset;
                    out_row[ox] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
                }
            }
        }
    }
}

/* Fully connected (Gemm / MatMul with a constant operand): x is [rows][in_c], weights
 * [out_c][in_c]; y[r][n] = clamp(requantize(bias[n] + sum_k (x[r][k] + input_offset) w[n][k],
 * output_multiplier[n], output_shift[n]) + output_offset). rows travels in in_h. */
void gd_fully_connected_s8(const gd_conv_params_t *p, const int8_t *input, int8_t *output)
{
    int32_t r, n, k;
    for (r = 0; r < p->in_h; ++r) {
        const int8_t *x = input + (size_t)r * (size_t)p->in_c;
        for (n = 0; n < p->out_c; ++n) {
            const int8_t *w = p->weights + (size_t)n * (size_t)p->in_c;
            int32_t acc = p->bias[n], y;  /* fits int32: proved per channel by derive_params */
            for (k = 0; k < p->in_c; ++k) {
                acc += ((int32_t)x[k] + p->input_offset) * (int32_t)w[k];
            }
            y = gd_requantize(acc, p->output_multiplier[n], p->output_shift[n]) + p->output_offset;
            output[(size_t)r * (size_t)p->out_c + (size_t)n] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
        }
    }
}
