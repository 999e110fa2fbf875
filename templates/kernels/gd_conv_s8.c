/* gd_conv_s8.c - int8 2-D convolution, NHWC, grouped (depthwise when groups == in_c).
 *
 * Reference semantics (gideon_deploy/interp/int8.py, op Conv):
 *   acc[oy, ox, oc] = bias[oc] + sum_{ky, kx, ic} (x[iy, ix, g*cpg + ic] + input_offset) * w[oc, ky, kx, ic]
 *   iy = oy * stride_h - pad_top + ky * dilation_h, ix likewise, g = oc / (out_c / groups),
 *   cpg = in_c / groups; taps outside the input are skipped (padding with the input zero
 *   point contributes exactly 0)
 *   y = clamp(gd_requantize(acc, output_multiplier[oc], output_shift[oc]) + output_offset,
 *             activation_min, activation_max)
 * Weights are symmetric (zero point 0), OHWI: [out_c][kernel_h][kernel_w][in_c/groups] (Python
 * reorders ONNX's OIHW): per output channel the taps are contiguous, in the input's order.
 * Only output rows band->row_begin .. row_end - 1 are computed; `input` points at input row
 * band->in_row0 and `output` at output row band->row_begin, so the same call runs on a whole
 * tensor or on the sliding line buffers of a tiled segment.
 */
#include "gd_kernels.h"

/* One output pixel's window: the real taps and where its input pixels are. */
typedef struct {
    int32_t ky0, ky1, kx0, kx1, iy0, ix0;  /* real taps [ky0, ky1) x [kx0, kx1); tap (0, 0) would be at
                                            * (iy0, ix0), rows counted from `base` (may be negative) */
    const int8_t *base;                    /* the input as passed: row band->in_row0 */
} window_t;

static void window_at(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input, int32_t oy, int32_t ox,
                      window_t *win)
{
    gd_window_taps(oy, p->stride_h, p->pad_top, p->dilation_h, p->in_h, p->kernel_h, &win->ky0, &win->ky1);
    gd_window_taps(ox, p->stride_w, p->pad_left, p->dilation_w, p->in_w, p->kernel_w, &win->kx0, &win->kx1);
    win->iy0 = oy * p->stride_h - p->pad_top - band->in_row0;
    win->ix0 = ox * p->stride_w - p->pad_left;
    win->base = input;
}

static const int8_t *pixel(const gd_conv_params_t *p, const window_t *win, int32_t ky, int32_t kx)
{
    const int32_t iy = win->iy0 + ky * p->dilation_h, ix = win->ix0 + kx * p->dilation_w;
    return win->base + ((size_t)iy * (size_t)p->in_w + (size_t)ix) * (size_t)p->in_c;
}

static int8_t finish(const gd_conv_params_t *p, int32_t oc, int32_t acc)
{
    const int32_t y = gd_requantize(acc, p->output_multiplier[oc], p->output_shift[oc]) + p->output_offset;
    return (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
}

/* Four output channels [oc, oc + 4) of one group at once: each input value is loaded once for
 * four weights, the accumulators stay in registers.
 * Hazard: the int32 accumulator. |x + offset| <= 255 and |w| <= 127; derive_params proved
 * sum |w| * 255 + |bias| < 2^31 for this layer before any C was generated, so no partial sum
 * overflows, and integer sums do not depend on their order. */
static void conv4(const gd_conv_params_t *p, const window_t *win, int32_t oc, int32_t cin0, int8_t *out)
{
    const int32_t cpg = p->in_c / p->groups;
    const size_t taps = (size_t)(p->kernel_h * p->kernel_w * cpg);
    const int8_t *w0 = p->weights + (size_t)oc * taps, *w1 = w0 + taps, *w2 = w1 + taps, *w3 = w2 + taps;
    int32_t a0 = p->bias[oc], a1 = p->bias[oc + 1], a2 = p->bias[oc + 2], a3 = p->bias[oc + 3];
    int32_t ky, kx, ic;
    for (ky = win->ky0; ky < win->ky1; ++ky) {
        for (kx = win->kx0; kx < win->kx1; ++kx) {
            const int8_t *x = pixel(p, win, ky, kx) + cin0;
            const size_t k = (size_t)(ky * p->kernel_w + kx) * (size_t)cpg;
            for (ic = 0; ic < cpg; ++ic) {
                const int32_t v = (int32_t)x[ic] + p->input_offset;
                a0 += v * w0[k + (size_t)ic];
                a1 += v * w1[k + (size_t)ic];
                a2 += v * w2[k + (size_t)ic];
                a3 += v * w3[k + (size_t)ic];
            }
        }
    }
    out[oc] = finish(p, oc, a0);
    out[oc + 1] = finish(p, oc + 1, a1);
    out[oc + 2] = finish(p, oc + 2, a2);
    out[oc + 3] = finish(p, oc + 3, a3);
}

static void conv1(const gd_conv_params_t *p, const window_t *win, int32_t oc, int32_t cin0, int8_t *out)
{
    const int32_t cpg = p->in_c / p->groups;
    const int8_t *w = p->weights + (size_t)oc * (size_t)(p->kernel_h * p->kernel_w * cpg);
    int32_t acc = p->bias[oc], ky, kx, ic;
    for (ky = win->ky0; ky < win->ky1; ++ky) {
        for (kx = win->kx0; kx < win->kx1; ++kx) {
            const int8_t *x = pixel(p, win, ky, kx) + cin0;
            const int8_t *wk = w + (size_t)(ky * p->kernel_w + kx) * (size_t)cpg;
            for (ic = 0; ic < cpg; ++ic) {
                acc += ((int32_t)x[ic] + p->input_offset) * (int32_t)wk[ic];
            }
        }
    }
    out[oc] = finish(p, oc, acc);
}

#if GD_HELIUM
/* gd_requantize of four accumulators with per-lane multipliers and shifts (the lane-wise form of
 * gd_requantize_x4: the decrement of negative values where shift < 0 is (v >> 31) & (shift >> 31)),
 * then the output offset and clamp. */
static inline int32x4_t requant_channels(int32x4_t acc, int32x4_t m, int32x4_t shift, int32_t offset, int32x4_t lo,
                                         int32x4_t hi)
{
    const int32x4_t zero = vdupq_n_s32(0);
    int32x4_t v = vqrdmulhq_s32(vshlq_s32(acc, vmaxq_s32(shift, zero)), m);
    v = vaddq_s32(v, vandq_s32(vshrq_n_s32(v, 31), vshrq_n_s32(shift, 31)));
    v = vrshlq_s32(v, vminq_s32(shift, zero));
    return vminq_s32(vmaxq_s32(vaddq_n_s32(v, offset), lo), hi);
}

/* A convolution of a one-channel input (the stem of a grey-scale network), one output pixel:
 * 16 output channels at a time in four int32 vectors, each real tap's input value broadcast
 * onto the channels' weights (OHWI with one input channel: channel oc's tap t at
 * weights[oc * taps + t], gathered with lane offsets 0, taps, 2 taps, 3 taps). */
/* Output channels [oc, oc + 16) of one pixel; `full` (a constant at each call, so the compiler
 * makes two copies) when all 16 exist: then the gathers need no predicate. */
static inline void conv_c1_block(const gd_conv_params_t *p, const window_t *win, int32_t oc, int8_t *out,
                                 const int full)
{
    const int32_t taps = p->kernel_h * p->kernel_w, in_offset = p->input_offset, step = p->dilation_w;
    const size_t block = (size_t)(4 * taps);
    const uint32x4_t lanes = vmulq_n_u32(vidupq_n_u32(0u, 1), (uint32_t)taps);
    const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
    const int32_t *bias = p->bias + oc, *mult = p->output_multiplier + oc, *shift = p->output_shift + oc;
    const int32_t left = p->out_c - oc;
    /* four vectors of four channels, explicit (an array of vectors would live on the stack) */
    const mve_pred16_t p0 = vctp32q((uint32_t)left), p1 = vctp32q((uint32_t)(left > 4 ? left - 4 : 0));
    const mve_pred16_t p2 = vctp32q((uint32_t)(left > 8 ? left - 8 : 0));
    const mve_pred16_t p3 = vctp32q((uint32_t)(left > 12 ? left - 12 : 0));
    int32x4_t a0 = vldrwq_z_s32(bias, p0), a1 = vldrwq_z_s32(bias + 4, p1);
    int32x4_t a2 = vldrwq_z_s32(bias + 8, p2), a3 = vldrwq_z_s32(bias + 12, p3);
    int32_t ky, kx;
    for (ky = win->ky0; ky < win->ky1; ++ky) {
        const int8_t *x = pixel(p, win, ky, win->kx0);
        const int8_t *w = p->weights + (size_t)oc * (size_t)taps + (size_t)(ky * p->kernel_w + win->kx0);
        for (kx = win->kx0; kx < win->kx1; ++kx) {
            const int32_t v = (int32_t)*x + in_offset;
            if (full) {
                a0 = vmlaq_n_s32(a0, vldrbq_gather_offset_s32(w, lanes), v);
                a1 = vmlaq_n_s32(a1, vldrbq_gather_offset_s32(w + block, lanes), v);
                a2 = vmlaq_n_s32(a2, vldrbq_gather_offset_s32(w + 2 * block, lanes), v);
                a3 = vmlaq_n_s32(a3, vldrbq_gather_offset_s32(w + 3 * block, lanes), v);
            } else {
                a0 = vmlaq_n_s32(a0, vldrbq_gather_offset_z_s32(w, lanes, p0), v);
                a1 = vmlaq_n_s32(a1, vldrbq_gather_offset_z_s32(w + block, lanes, p1), v);
                a2 = vmlaq_n_s32(a2, vldrbq_gather_offset_z_s32(w + 2 * block, lanes, p2), v);
                a3 = vmlaq_n_s32(a3, vldrbq_gather_offset_z_s32(w + 3 * block, lanes, p3), v);
            }
            x += step;   /* one input channel: the next tap's pixel */
            w += 1;
        }
    }
    vstrbq_p_s32(out + oc, requant_channels(a0, vldrwq_z_s32(mult, p0), vldrwq_z_s32(shift, p0), p->output_offset,
                                            lo, hi), p0);
    vstrbq_p_s32(out + oc + 4, requant_channels(a1, vldrwq_z_s32(mult + 4, p1), vldrwq_z_s32(shift + 4, p1),
                                                p->output_offset, lo, hi), p1);
    vstrbq_p_s32(out + oc + 8, requant_channels(a2, vldrwq_z_s32(mult + 8, p2), vldrwq_z_s32(shift + 8, p2),
                                                p->output_offset, lo, hi), p2);
    vstrbq_p_s32(out + oc + 12, requant_channels(a3, vldrwq_z_s32(mult + 12, p3), vldrwq_z_s32(shift + 12, p3),
                                                 p->output_offset, lo, hi), p3);
}

static void conv_c1_helium(const gd_conv_params_t *p, const window_t *win, int8_t *out)
{
    int32_t oc;
    for (oc = 0; oc + 16 <= p->out_c; oc += 16) {
        conv_c1_block(p, win, oc, out, 1);
    }
    if (oc < p->out_c) {
        conv_c1_block(p, win, oc, out, 0);
    }
}
#endif

void gd_conv_s8(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const int32_t cpg_in = p->in_c / p->groups, cpg_out = p->out_c / p->groups;
    int32_t oy, ox, g, oc;
    window_t win;
    for (oy = band->row_begin; oy < band->row_end; ++oy) {
        for (ox = 0; ox < p->out_w; ++ox) {
            int8_t *out = output + ((size_t)(oy - band->row_begin) * (size_t)p->out_w + (size_t)ox) * (size_t)p->out_c;
            window_at(p, band, input, oy, ox, &win);
#if GD_HELIUM
            if (p->in_c == 1 && p->groups == 1) {
                conv_c1_helium(p, &win, out);
                continue;
            }
#endif
            for (g = 0; g < p->groups; ++g) {
                const int32_t end = (g + 1) * cpg_out;
                for (oc = g * cpg_out; oc + 4 <= end; oc += 4) {
                    conv4(p, &win, oc, g * cpg_in, out);
                }
                for (; oc < end; ++oc) {
                    conv1(p, &win, oc, g * cpg_in, out);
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
