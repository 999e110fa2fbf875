/* gd_move_s8.c - int8 data movement, rescales and table lookups.
 * Nothing here does arithmetic on values except the requantization rule of gd_common.h and
 * table lookups whose tables Python computed.
 */
#include <string.h>

#include "gd_kernels.h"

/* count bytes from input to output, front to back (memmove: the two may overlap). */
void gd_copy_s8(const int8_t *input, int8_t *output, int32_t count)
{
#if GD_HELIUM
    int32_t i;
    if (input == output) {
        return;
    }
    for (i = 0; i + 16 <= count; i += 16) {   /* short runs (a pixel's channels): no call */
        vst1q_s8(output + i, vld1q_s8(input + i));
    }
    if (i < count) {                          /* the tail, one predicated move */
        const mve_pred16_t pr = vctp8q((uint32_t)(count - i));
        vstrbq_p_s8(output + i, vldrbq_z_s8(input + i, pr), pr);
    }
#else
    if (count > 0 && input != output) {
        memmove(output, input, (size_t)count);
    }
#endif
}


/* y = clamp(requantize((x + input_offset) << left_shift, multiplier, shift) + output_offset); a copy when
 * identity (or p NULL). Works in place (input == output). The Helium path: vqrdmulh is the SRDHM of
 * gd_requantize; the rounding shift vrshl rounds half up, so a negative value is first decremented
 * (RoundingDivideByPOT rounds half away from zero): (x - 1 + 2^(e-1)) >> e is exactly that for x < 0. */
void gd_requant_s8(const gd_requant_params_t *p, const int8_t *input, int8_t *output, int32_t count)
{
    int32_t i;
    if (p == NULL || p->identity) {
        gd_copy_s8(input, output, count);
        return;
    }
#if GD_HELIUM
    {
        /* (x + input_offset) * scale as one multiply-add onto the constant input_offset * scale */
        const gd_requant_x4_t r = gd_requant_x4(p->left_shift, p->multiplier, p->shift);
        const int32x4_t base = vdupq_n_s32(p->input_offset * r.scale);
        const int32_t offset = p->output_offset;
        const int32x4_t lo = vdupq_n_s32(p->activation_min), hi = vdupq_n_s32(p->activation_max);
        for (i = 0; i + 4 <= count; i += 4) {
            const int32x4_t v = gd_requantize_x4(vmlaq_n_s32(base, vldrbq_s32(input + i), r.scale), &r);
            vstrbq_s32(output + i, vminq_s32(vmaxq_s32(vaddq_n_s32(v, offset), lo), hi));
        }
        if (i < count) {
            const mve_pred16_t pr = vctp32q((uint32_t)(count - i));
            const int32x4_t v = gd_requantize_x4(vmlaq_n_s32(base, vldrbq_z_s32(input + i, pr), r.scale), &r);
            vstrbq_p_s32(output + i, vminq_s32(vmaxq_s32(vaddq_n_s32(v, offset), lo), hi), pr);
        }
    }
#else
    for (i = 0; i < count; ++i) {
        output[i] = (int8_t)gd_requant_one(p, input[i]);
    }
#endif
}

/* y = table[x + table_offset], per channel: table[c * 256 + x + table_offset]. table_offset is
 * -qmin of the input (128 for int8), so the index is always in [0, 255]. `input` starts at a
 * channel-0 element (a whole tensor or a band of NHWC rows). */
void gd_lut_s8(const gd_lut_params_t *p, const int8_t *input, int8_t *output, int32_t count)
{
    int32_t i;
    for (i = 0; i < count; ++i) {
        const int32_t c = (p->channel_axis >= 0) ? (i / p->inner) % p->channels : 0;
        output[i] = p->table[c * 256 + (int32_t)input[i] + p->table_offset];
    }
}

/* Concat: out[o, offset_k + j] = requant_k(in_k[o, j]) for outer index o, j < inner[k]. */
void gd_concat_s8(const gd_concat_params_t *p, const int8_t *const *inputs, int8_t *output)
{
    int32_t k, o, offset = 0;
    for (k = 0; k < p->num_inputs; ++k) {
        const int8_t *in = (p->input_consts[k] != NULL) ? p->input_consts[k] : inputs[k];
        if (p->outer == 1 || p->inner[k] == p->out_inner) {   /* one contiguous block */
            gd_requant_s8(&p->inputs[k], in, output + offset, p->outer * p->inner[k]);
        } else {
            for (o = 0; o < p->outer; ++o) {
                gd_requant_s8(&p->inputs[k], in + (size_t)o * (size_t)p->inner[k],
                              output + (size_t)o * (size_t)p->out_inner + (size_t)offset, p->inner[k]);
            }
        }
        offset += p->inner[k];
    }
}

/* A 4-D strided gather (Reshape, Transpose, Slice, Gather, Split as index arithmetic that
 * Python lowered to start + strides, on both sides; input strides may be negative for a
 * reversing Slice). */
void gd_gather_s8(const gd_gather_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t *s = p->in_strides, *o = p->out_strides;
    int32_t a, b, c, d;
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                const int32_t src = p->start + a * s[0] + b * s[1] + c * s[2];
                const int32_t dst = p->out_start + a * o[0] + b * o[1] + c * o[2];
                if (s[3] == 1 && o[3] == 1) {   /* a contiguous run (a Slice of channels, a Concat part) */
                    gd_copy_s8(input + src, output + dst, p->out_shape[3]);
                    continue;
                }
                for (d = 0; d < p->out_shape[3]; ++d) {
                    output[dst + d * o[3]] = input[src + d * s[3]];
                }
            }
        }
    }
}

/* ONNX DepthToSpace on one image, NHWC: x [H][W][C*b*b] -> y [H*b][W*b][C], output rows
 * band->row_begin .. row_end - 1 (input row oy / b, `input` pointing at row band->in_row0).
 * DCR (ONNX default): x channel = (by * b + bx) * C + c; CRD: x channel = (c * b + by) * b + bx. */
void gd_depth_to_space_s8(const gd_depth_to_space_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const int32_t b = p->blocksize;
    const int32_t out_w = p->in_w * b, in_c = p->out_c * b * b, run = b * p->out_c;
    int32_t c, y, x;
    for (y = band->row_begin; y < band->row_end; ++y) {
        const int8_t *row = input + (size_t)(y / b - band->in_row0) * (size_t)p->in_w * (size_t)in_c;
        const int32_t by = y % b;
        int8_t *out_row = output + (size_t)(y - band->row_begin) * (size_t)out_w * (size_t)p->out_c;
        if (!p->crd || p->out_c == 1) {
            /* DCR (or one channel): input pixel xi gives the b output pixels b xi .. b xi + b - 1 of this
               row as one run of b * C values, at channel by * b * C */
            const int8_t *px = row + (size_t)by * (size_t)run;
            for (x = 0; x < p->in_w; ++x, px += in_c) {
                gd_copy_s8(px, out_row + (size_t)x * (size_t)run, run);
            }
            continue;
        }
        for (x = 0; x < out_w; ++x) {
            const int8_t *px = row + (size_t)(x / b) * (size_t)in_c;
            const int32_t bx = x % b;
            int8_t *out = out_row + (size_t)x * (size_t)p->out_c;
            for (c = 0; c < p->out_c; ++c) {
                out[c] = px[(c * b + by) * b + bx];
            }
        }
    }
}

/* The innermost map of a Pad: when it is one contiguous run (index[d] = d - lo for d in [lo, lo + n),
 * -1 elsewhere) returns 1 with lo and n, so every line is pad values, a copy, pad values. */
int32_t gd_pad_run(const int32_t *index, int32_t size, int32_t *lo, int32_t *n)
{
    int32_t d = 0, start;
    while (d < size && index[d] < 0) {
        ++d;
    }
    start = d;
    while (d < size && index[d] == d - start) {
        ++d;
    }
    *lo = start;
    *n = d - start;
    while (d < size && index[d] < 0) {
        ++d;
    }
    return d == size;
}

/* One padded line of `size` values: lo pad values, n values from src, the rest pad values (src
 * may be NULL when n is 0). */
void gd_pad_line(const int8_t *src, int8_t *out, int32_t lo, int32_t n, int32_t size, int32_t value)
{
    memset(out, value, (size_t)lo);
    gd_copy_s8(src, out + lo, n);
    memset(out + lo + n, value, (size_t)(size - lo - n));
}

void gd_pad_s8(const gd_pad_params_t *p, const int8_t *input, int8_t *output)
{
    const int32_t *i0 = p->index, *i1 = i0 + p->out_shape[0], *i2 = i1 + p->out_shape[1], *i3 = i2 + p->out_shape[2];
    int32_t a, b, c, d, lo, n;
    const int runs = p->in_strides[3] == 1 && gd_pad_run(i3, p->out_shape[3], &lo, &n);
    size_t o = 0;
    for (a = 0; a < p->out_shape[0]; ++a) {
        for (b = 0; b < p->out_shape[1]; ++b) {
            for (c = 0; c < p->out_shape[2]; ++c) {
                if (runs) {
                    const int inside = i0[a] >= 0 && i1[b] >= 0 && i2[c] >= 0;
                    gd_pad_line(inside ? input + i0[a] * p->in_strides[0] + i1[b] * p->in_strides[1] +
                                             i2[c] * p->in_strides[2] : NULL,
                                output + o, lo, inside ? n : 0, p->out_shape[3], p->pad_value);
                    o += (size_t)p->out_shape[3];
                    continue;
                }
                for (d = 0; d < p->out_shape[3]; ++d) {
                    const int inside = i0[a] >= 0 && i1[b] >= 0 && i2[c] >= 0 && i3[d] >= 0;
                    output[o++] = inside ? input[i0[a] * p->in_strides[0] + i1[b] * p->in_strides[1] +
                                                 i2[c] * p->in_strides[2] + i3[d] * p->in_strides[3]]
                                         : (int8_t)p->pad_value;
                }
            }
        }
    }
}
