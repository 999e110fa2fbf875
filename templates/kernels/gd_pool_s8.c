/* gd_pool_s8.c - int8 max pooling, NCHW.
 *
 * Reference semantics (interp/int8.py, op MaxPool): y[c, oy, ox] = max over the window
 * x[c, oy*stride_h - pad_top + ky*dilation_h, ...] of the taps inside the input; padded taps
 * never win (ONNX pads MaxPool with -inf). Max commutes with the monotone affine map
 * between equal input and output quantization, so no requantization happens: the
 * quantizer gives MaxPool's output its input's scale and zero point. The window always
 * holds at least one real tap (ONNX requires pads < kernel), so -128 never leaks in.
 */
#include "gd_kernels.h"

void gd_maxpool_s8(const gd_maxpool_params_t *p, const gd_band_t *band, const int8_t *input,
                   int8_t *output)
{
    int32_t c, oy, ox, ky, kx;
    for (c = 0; c < p->channels; ++c) {
        const int8_t *in_c = input + (size_t)c * (size_t)band->in_rows * (size_t)p->in_w;
        int8_t *out_c = output + (size_t)c * (size_t)band->out_rows * (size_t)p->out_w;
        for (oy = band->row_begin; oy < band->row_end; ++oy) {
            for (ox = 0; ox < p->out_w; ++ox) {
                int32_t best = -128;
                for (ky = 0; ky < p->kernel_h; ++ky) {
                    const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                    if (iy < 0 || iy >= p->in_h) {
                        continue;
                    }
                    for (kx = 0; kx < p->kernel_w; ++kx) {
                        const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                        if (ix >= 0 && ix < p->in_w) {
                            const int32_t v = in_c[(size_t)(iy - band->in_row0) * (size_t)p->in_w + (size_t)ix];
                            best = (v > best) ? v : best;
                        }
                    }
                }
                out_c[(size_t)(oy - band->out_row0) * (size_t)p->out_w + (size_t)ox] = (int8_t)best;
            }
        }
    }
}
