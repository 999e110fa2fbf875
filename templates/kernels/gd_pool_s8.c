/* gd_pool_s8.c - int8 max / average pooling and global pooling, NHWC, banded.
 *
 * Reference semantics (interp/int8.py, PoolParams):
 *   max:     y = requant(max of the window's real taps); padded taps never win (ONNX pads
 *            MaxPool with -inf) and every window holds a real tap (pads < kernel).
 *   average: acc = sum (x + input_offset) over the window's real taps, n = kernel_h*kernel_w
 *            when count_include_pad else the real taps; y = clamp(requantize(acc,
 *            count_multiplier[n], count_shift[n]) + output_offset) with acc shifted left by
 *            left_shift first (headroom, see intparams.py). |acc| <= 255 * n.
 * `input` points at input row band->in_row0 and `output` at output row band->row_begin, so
 * the same call runs on a whole tensor or on a sliding line buffer of a tiled segment. The
 * innermost loops run along the channels, contiguous in NHWC.
 */
#include "gd_kernels.h"

#define GD_POOL_CHUNK 64 /* channels accumulated at once by the average pool (int32 on the stack) */

void gd_maxpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const size_t in_row = (size_t)p->in_w * (size_t)p->channels;
    int32_t oy, ox, ky, kx, c;
    for (oy = band->row_begin; oy < band->row_end; ++oy) {
        int32_t ky0, ky1;
        gd_window_taps(oy, p->stride_h, p->pad_top, p->dilation_h, p->in_h, p->kernel_h, &ky0, &ky1);
        for (ox = 0; ox < p->out_w; ++ox) {
            int8_t *out = output + ((size_t)(oy - band->row_begin) * (size_t)p->out_w + (size_t)ox) * (size_t)p->channels;
            int32_t kx0, kx1;
            gd_window_taps(ox, p->stride_w, p->pad_left, p->dilation_w, p->in_w, p->kernel_w, &kx0, &kx1);
#if GD_HELIUM
            {   /* 16 channels per vector, a predicated tail; pointers stepped, not recomputed */
                const size_t channels = (size_t)p->channels, step_x = (size_t)p->dilation_w * channels;
                const size_t step_y = (size_t)p->dilation_h * in_row;
                const int8_t *first = input + (size_t)(oy * p->stride_h - p->pad_top + ky0 * p->dilation_h -
                                                       band->in_row0) * in_row +
                                      (size_t)(ox * p->stride_w - p->pad_left + kx0 * p->dilation_w) * channels;
                for (c = 0; c < p->channels; c += 16) {
                    const mve_pred16_t pr = vctp8q((uint32_t)(p->channels - c));
                    const int8_t *row = first + c;
                    int8x16_t m = vdupq_n_s8(-128);
                    for (ky = ky0; ky < ky1; ++ky, row += step_y) {
                        const int8_t *x = row;
                        for (kx = kx0; kx < kx1; ++kx, x += step_x) {
                            m = vmaxq_s8(m, vldrbq_z_s8(x, pr));
                        }
                    }
                    vstrbq_p_s8(out + c, m, pr);
                }
            }
#else
            for (c = 0; c < p->channels; ++c) {
                out[c] = -128;
            }
            for (ky = ky0; ky < ky1; ++ky) {
                const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                for (kx = kx0; kx < kx1; ++kx) {
                    const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                    const int8_t *x = input + (size_t)(iy - band->in_row0) * in_row + (size_t)ix * (size_t)p->channels;
                    for (c = 0; c < p->channels; ++c) {
                        out[c] = (x[c] > out[c]) ? x[c] : out[c];
                    }
                }
            }
#endif
            gd_requant_s8(p->requant, out, out, p->channels);   /* in place; nothing when NULL or identity */
        }
    }
}

void gd_avgpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const size_t in_row = (size_t)p->in_w * (size_t)p->channels;
    int32_t acc[GD_POOL_CHUNK];
    int32_t oy, ox, ky, kx, c, c0;
    for (oy = band->row_begin; oy < band->row_end; ++oy) {
        int32_t ky0, ky1;
        gd_window_taps(oy, p->stride_h, p->pad_top, p->dilation_h, p->in_h, p->kernel_h, &ky0, &ky1);
        for (ox = 0; ox < p->out_w; ++ox) {
            int8_t *out = output + ((size_t)(oy - band->row_begin) * (size_t)p->out_w + (size_t)ox) * (size_t)p->channels;
            int32_t kx0, kx1, n;
            gd_window_taps(ox, p->stride_w, p->pad_left, p->dilation_w, p->in_w, p->kernel_w, &kx0, &kx1);
            n = p->count_include_pad ? p->kernel_h * p->kernel_w : (ky1 - ky0) * (kx1 - kx0);
#if GD_HELIUM
            {   /* four channels per vector: sum x over the real taps, + taps * input_offset (the
                   same exact sum), then gd_requantize_x4 with the divisor's multiplier */
                const size_t channels = (size_t)p->channels, step_x = (size_t)p->dilation_w * channels;
                const size_t step_y = (size_t)p->dilation_h * in_row;
                const int8_t *first = input + (size_t)(oy * p->stride_h - p->pad_top + ky0 * p->dilation_h -
                                                       band->in_row0) * in_row +
                                      (size_t)(ox * p->stride_w - p->pad_left + kx0 * p->dilation_w) * channels;
                const gd_requant_x4_t r = gd_requant_x4(p->left_shift, p->count_multiplier[n], p->count_shift[n]);
                const int32_t base = (ky1 - ky0) * (kx1 - kx0) * p->input_offset;
                const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
                for (c = 0; c < p->channels; c += 4) {
                    const mve_pred16_t pr = vctp32q((uint32_t)(p->channels - c));
                    const int8_t *row = first + c;
                    int32x4_t sum = vdupq_n_s32(base), y;
                    for (ky = ky0; ky < ky1; ++ky, row += step_y) {
                        const int8_t *x = row;
                        for (kx = kx0; kx < kx1; ++kx, x += step_x) {
                            sum = vaddq_s32(sum, vldrbq_z_s32(x, pr));
                        }
                    }
                    y = gd_requantize_x4(vmulq_n_s32(sum, r.scale), &r);
                    vstrbq_p_s32(out + c, vminq_s32(vmaxq_s32(vaddq_n_s32(y, p->output_offset), lo), hi), pr);
                }
                continue;
            }
#endif
            for (c0 = 0; c0 < p->channels; c0 += GD_POOL_CHUNK) {
                const int32_t c1 = (c0 + GD_POOL_CHUNK < p->channels) ? c0 + GD_POOL_CHUNK : p->channels;
                for (c = c0; c < c1; ++c) {
                    acc[c - c0] = 0;
                }
                for (ky = ky0; ky < ky1; ++ky) {
                    const int32_t iy = oy * p->stride_h - p->pad_top + ky * p->dilation_h;
                    for (kx = kx0; kx < kx1; ++kx) {
                        const int32_t ix = ox * p->stride_w - p->pad_left + kx * p->dilation_w;
                        const int8_t *x = input + (size_t)(iy - band->in_row0) * in_row + (size_t)ix * (size_t)p->channels;
                        for (c = c0; c < c1; ++c) {
                            acc[c - c0] += (int32_t)x[c] + p->input_offset;
                        }
                    }
                }
                for (c = c0; c < c1; ++c) {
                    const int32_t y = gd_requantize(gd_shl(acc[c - c0], p->left_shift), p->count_multiplier[n],
                                                    p->count_shift[n]) + p->output_offset;
                    out[c] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
                }
            }
        }
    }
}

/* Global average (sum then one requantize; |sum| <= 255 * count, checked in Python) or max,
 * over the count = H * W pixels of an NHWC map. */
void gd_global_pool_s8(const gd_global_pool_params_t *p, int32_t is_max, const int8_t *input, int8_t *output)
{
    int32_t c, i;
    for (c = 0; c < p->channels; ++c) {
        int32_t acc = is_max ? -128 : 0, y;
        for (i = 0; i < p->count; ++i) {
            const int32_t v = input[(size_t)i * (size_t)p->channels + (size_t)c];
            if (is_max) {
                acc = (v > acc) ? v : acc;
            } else {
                acc += v + p->input_offset;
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
 * value, then requantize((x + input_offset) << left_shift). Over the stored 4-D view; the
 * result of kept index (a, b, c, d) goes to out_strides; |sum| <= 255 * count (checked in Python). */
void gd_reduce_s8(const gd_reduce_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t *n = p->in_shape, *o = p->out_strides;
    const int32_t s3 = 1, s2 = n[3], s1 = n[2] * n[3], s0 = n[1] * n[2] * n[3];
    int32_t a, b, c, d, i, j, k, l;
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
                    output[a * o[0] + b * o[1] + c * o[2] + d * o[3]] = (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
                }
            }
        }
    }
}
