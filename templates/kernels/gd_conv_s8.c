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

/* The taps k in [0, kernel) whose input coordinate o*stride - pad + k*dilation lies in [0, size). */
static void valid_taps(int32_t o, int32_t stride, int32_t pad, int32_t dilation, int32_t kernel, int32_t size,
                       int32_t *k_begin, int32_t *k_end)
{
    const int32_t base = o * stride - pad;
    int32_t lo = 0, hi = kernel;
    while (lo < hi && base + lo * dilation < 0) {
        lo++;
    }
    while (hi > lo && base + (hi - 1) * dilation >= size) {
        hi--;
    }
    *k_begin = lo;
    *k_end = hi;
}

void gd_conv_s8(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const int32_t in_c_per_group = p->in_c / p->groups;
    const int32_t out_c_per_group = p->out_c / p->groups;
    const size_t plane = (size_t)band->in_rows * (size_t)p->in_w;
    int32_t oc, oy, ox, ic, ky, kx;
    for (oc = 0; oc < p->out_c; ++oc) {
        const int32_t group = oc / out_c_per_group;
        const int8_t *w_oc = p->weights + (size_t)oc * (size_t)(in_c_per_group * p->kernel_h * p->kernel_w);
        const int8_t *in_g = input + (size_t)(group * in_c_per_group) * plane;
        for (oy = band->row_begin; oy < band->row_end; ++oy) {
            int32_t ky0, ky1;
            int8_t *out_row = output + ((size_t)oc * (size_t)band->out_rows + (size_t)(oy % band->out_rows)) * (size_t)p->out_w;
            valid_taps(oy, p->stride_h, p->pad_top, p->dilation_h, p->kernel_h, p->in_h, &ky0, &ky1);
            for (ox = 0; ox < p->out_w; ++ox) {
                const int32_t ix0 = ox * p->stride_w - p->pad_left;
                int32_t kx0, kx1, out;
                /* Hazard: the int32 accumulator. |x + offset| <= 255 and |w| <= 127, so each
                 * product is < 2^15; derive_params proved sum |w| * 255 + |bias| < 2^31 for
                 * this layer before any C was generated, so no partial sum can overflow. */
                int32_t acc = p->bias[oc];
                valid_taps(ox, p->stride_w, p->pad_left, p->dilation_w, p->kernel_w, p->in_w, &kx0, &kx1);
                for (ic = 0; ic < in_c_per_group; ++ic) {
                    const int8_t *in_c = in_g + (size_t)ic * plane;
                    const int8_t *w_c = w_oc + (size_t)(ic * p->kernel_h * p->kernel_w);
                    for (ky = ky0; ky < ky1; ++ky) {
                        /* Taps outside the input are skipped: ONNX pads Conv with the input zero
                         * point, which contributes (zp + input_offset) * w = 0. */
                        const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                        const int8_t *row = in_c + (size_t)(iy % band->in_rows) * (size_t)p->in_w;
                        const int8_t *w_row = w_c + ky * p->kernel_w;
                        for (kx = kx0; kx < kx1; ++kx) {
                            acc += ((int32_t)row[ix0 + kx * p->dilation_w] + p->input_offset) * (int32_t)w_row[kx];
                        }
                    }
                }
                out = gd_requantize(acc, p->output_multiplier[oc], p->output_shift[oc]) + p->output_offset;
                out_row[ox] = (int8_t)gd_clamp(out, p->activation_min, p->activation_max);
            }
        }
    }
}
