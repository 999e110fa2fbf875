/* gd_conv2d_s8.c - int8 2-D convolution, NCHW, grouped (depthwise when groups == in_c).
 *
 * Reference semantics (gideon_deploy/interp/int8.py, op Conv):
 *   acc[oc, oy, ox] = bias[oc] + sum_{ic, ky, kx} (x[ic, iy, ix] + input_offset) * w[oc, ic, ky, kx]
 *   iy = oy * stride_h - pad_top + ky * dilation_h, ix likewise; taps outside the input are
 *   skipped (padding with the input zero point contributes exactly 0)
 *   y = clamp(gd_requantize(acc, output_multiplier[oc], output_shift[oc]) + output_offset,
 *             act_min, act_max)
 * Weights are symmetric (zero point 0), OIHW as in ONNX. Only output rows
 * band->row_begin .. row_end - 1 are computed, and rows are addressed modulo band->in_rows /
 * out_rows: the same call runs on a whole tensor (rows = height) or on the rolling line
 * buffers of a tiled segment.
 */
#include "gd_kernels.h"

void gd_conv_s8(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input,
                  int8_t *output)
{
    const int32_t in_c_per_group = p->in_c / p->groups;
    const int32_t out_c_per_group = p->out_c / p->groups;
    int32_t oc, oy, ox, ic, ky, kx;
    for (oc = 0; oc < p->out_c; ++oc) {
        const int32_t group = oc / out_c_per_group;
        const int8_t *w_oc = p->weights + (size_t)oc * (size_t)(in_c_per_group * p->kernel_h * p->kernel_w);
        for (oy = band->row_begin; oy < band->row_end; ++oy) {
            for (ox = 0; ox < p->out_w; ++ox) {
                /* Hazard: the int32 accumulator. |x + offset| <= 255 and |w| <= 127, so
                 * each product is < 2^15; Python's check_int32 proves the whole sum fits
                 * for this layer's shapes before any C is generated. */
                int32_t acc = p->bias[oc];
                int32_t out;
                for (ic = 0; ic < in_c_per_group; ++ic) {
                    const int32_t c = group * in_c_per_group + ic;
                    for (ky = 0; ky < p->kernel_h; ++ky) {
                        const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                        if (iy < 0 || iy >= p->in_h) {
                            continue;
                        }
                        for (kx = 0; kx < p->kernel_w; ++kx) {
                            const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                            int32_t xv;
                            if (ix < 0 || ix >= p->in_w) {
                                continue;
                            }
                            xv = input[((size_t)c * (size_t)band->in_rows + (size_t)(iy % band->in_rows)) * (size_t)p->in_w + (size_t)ix];
                            acc += (xv + p->input_offset) * (int32_t)w_oc[(ic * p->kernel_h + ky) * p->kernel_w + kx];
                        }
                    }
                }
                out = gd_requantize(acc, p->output_multiplier[oc], p->output_shift[oc]) + p->output_offset;
                output[((size_t)oc * (size_t)band->out_rows + (size_t)(oy % band->out_rows)) * (size_t)p->out_w + (size_t)ox] =
                    (int8_t)gd_clamp(out, p->activation_min, p->activation_max);
            }
        }
    }
}
