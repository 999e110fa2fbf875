/* gd_pool_s8.c - int8 max / average pooling and global pooling, NCHW, banded.
 *
 * Reference semantics (interp/int8.py, PoolParams):
 *   max:     y = requant(max of the window's real taps); padded taps never win (ONNX pads
 *            MaxPool with -inf) and every window holds a real tap (pads < kernel).
 *   average: acc = sum (x + input_offset) over the window's real taps, n = kernel_h*kernel_w
 *            when count_include_pad else the real taps; y = clamp(requantize(acc,
 *            count_multiplier[n], count_shift[n]) + output_offset) with acc shifted left by
 *            left_shift first (headroom, see intparams.py). |acc| <= 255 * n.
 * Rows are addressed modulo band->in_rows / out_rows, so the same call runs on a whole
 * tensor (rows = height) or on a rolling line buffer of a tiled segment.
 */
#include "gd_kernels.h"

void gd_maxpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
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
                    const int8_t *row;
                    if (iy < 0 || iy >= p->in_h) {
                        continue;
                    }
                    row = in_c + (size_t)(iy % band->in_rows) * (size_t)p->in_w;
                    for (kx = 0; kx < p->kernel_w; ++kx) {
                        const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                        if (ix >= 0 && ix < p->in_w && row[ix] > best) {
                            best = row[ix];
                        }
                    }
                }
                out_c[(size_t)(oy % band->out_rows) * (size_t)p->out_w + (size_t)ox] = (int8_t)gd_requant_one(p->requant, best);
            }
        }
    }
}

void gd_avgpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    int32_t c, oy, ox, ky, kx;
    for (c = 0; c < p->channels; ++c) {
        const int8_t *in_c = input + (size_t)c * (size_t)band->in_rows * (size_t)p->in_w;
        int8_t *out_c = output + (size_t)c * (size_t)band->out_rows * (size_t)p->out_w;
        for (oy = band->row_begin; oy < band->row_end; ++oy) {
            for (ox = 0; ox < p->out_w; ++ox) {
                int32_t acc = 0, taps = 0, n, y;
                for (ky = 0; ky < p->kernel_h; ++ky) {
                    const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                    if (iy < 0 || iy >= p->in_h) {
                        continue;
                    }
                    for (kx = 0; kx < p->kernel_w; ++kx) {
                        const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                        if (ix >= 0 && ix < p->in_w) {
                            acc += (int32_t)in_c[(size_t)(iy % band->in_rows) * (size_t)p->in_w + (size_t)ix] + p->input_offset;
                            taps++;
                        }
                    }
                }
                n = p->count_include_pad ? p->kernel_h * p->kernel_w : taps;
                y = gd_requantize(gd_shl(acc, p->left_shift), p->count_multiplier[n], p->count_shift[n]) + p->output_offset;
                out_c[(size_t)(oy % band->out_rows) * (size_t)p->out_w + (size_t)ox] =
                    (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
            }
        }
    }
}

/* Global average (sum then one requantize; |sum| <= 255 * count, checked in Python) or max. */
void gd_global_pool_s8(const gd_global_pool_params_t *p, int32_t is_max, const int8_t *input, int8_t *output)
{
    int32_t c, i;
    for (c = 0; c < p->channels; ++c) {
        const int8_t *x = input + (size_t)c * (size_t)p->count;
        int32_t acc = is_max ? -128 : 0, y;
        for (i = 0; i < p->count; ++i) {
            if (is_max) {
                acc = (x[i] > acc) ? x[i] : acc;
            } else {
                acc += (int32_t)x[i] + p->input_offset;
            }
        }
        if (is_max) {
            acc += p->input_offset;
        }
        y = gd_requantize(gd_shl(acc, p->left_shift), p->multiplier, p->shift) + p->output_offset;
        output[c] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
    }
}

/* ReduceMean/Sum: requantize(sum(x + input_offset) << left_shift); ReduceMax/Min: the extreme
 * value, then requantize((x + input_offset) << left_shift). Output elements in row-major order
 * of the kept dimensions; |sum| <= 255 * count (checked in Python). */
void gd_reduce_s8(const gd_reduce_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t *n = p->in_shape;
    const int32_t s3 = 1, s2 = n[3], s1 = n[2] * n[3], s0 = n[1] * n[2] * n[3];
    int32_t a, b, c, d, i, j, k, l;
    size_t o = 0;
    for (a = 0; a < (p->axes[0] ? 1 : n[0]); ++a) {
        for (b = 0; b < (p->axes[1] ? 1 : n[1]); ++b) {
            for (c = 0; c < (p->axes[2] ? 1 : n[2]); ++c) {
                for (d = 0; d < (p->axes[3] ? 1 : n[3]); ++d) {
                    int32_t acc = p->is_max ? -128 : (p->is_min ? 127 : 0), y;
                    for (i = 0; i < (p->axes[0] ? n[0] : 1); ++i) {
                        for (j = 0; j < (p->axes[1] ? n[1] : 1); ++j) {
                            for (k = 0; k < (p->axes[2] ? n[2] : 1); ++k) {
                                for (l = 0; l < (p->axes[3] ? n[3] : 1); ++l) {
                                    const int32_t v = input[(a + i) * s0 + (b + j) * s1 + (c + k) * s2 + (d + l) * s3];
                                    if (p->is_max) {
                                        acc = (v > acc) ? v : acc;
                                    } else if (p->is_min) {
                                        acc = (v < acc) ? v : acc;
                                    } else {
                                        acc += v + p->input_offset;
                                    }
                                }
                            }
                        }
                    }
                    if (p->is_max || p->is_min) {
                        acc += p->input_offset;
                    }
                    y = gd_requantize(gd_shl(acc, p->left_shift), p->multiplier, p->shift) + p->output_offset;
                    output[o++] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
                }
            }
        }
    }
}
