/* gd_rows_s8.c - row-band versions of the element-wise and channel kernels (tiled segments).
 *
 * Each computes output rows [r->row_begin, r->row_end) exactly as its whole-tensor twin
 * (same per-element arithmetic, shared through gd_common.h / gd_kernels.h); only the
 * addressing differs: every row operand and the output point at their row row_begin, so
 * element (y, x, c) of a band is at ((y - row_begin) * width + x) * channels + c of an NHWC
 * buffer. Binary operands use the element strides of their whole-tensor params (stored order
 * N, H, W, C; 0 along a broadcast dimension, so a broadcast row is read at row 0).
 */
#include "gd_kernels.h"

static size_t operand_at(const int32_t *s, int32_t row, int32_t x, int32_t c)
{
    return (size_t)row * (size_t)s[1] + (size_t)x * (size_t)s[2] + (size_t)c * (size_t)s[3];
}

static size_t out_at(const gd_rows_t *r, int32_t row, int32_t x, int32_t c)
{
    return ((size_t)row * (size_t)r->width + (size_t)x) * (size_t)r->channels + (size_t)c;
}

void gd_add_rows_s8(const gd_add_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const + (size_t)r->row_begin * (size_t)p->input1_strides[1] : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const + (size_t)r->row_begin * (size_t)p->input2_strides[1] : input2;
    const int32_t *s1 = p->input1_strides, *s2 = p->input2_strides, pixel_row = r->width * r->channels;
    int32_t y, x, c;
    if (s1[3] == 1 && s2[3] == 1 && s1[2] == r->channels && s2[2] == r->channels && s1[1] == pixel_row &&
        s2[1] == pixel_row) {   /* both operands whole rows of the output's shape: one run */
        gd_add_flat_s8(p, x1, x2, output, (r->row_end - r->row_begin) * pixel_row);
        return;
    }
    for (y = 0; y < r->row_end - r->row_begin; ++y) {
        for (x = 0; x < r->width; ++x) {
            for (c = 0; c < r->channels; ++c) {
                output[out_at(r, y, x, c)] = gd_add_one(p, x1[operand_at(s1, y, x, c)], x2[operand_at(s2, y, x, c)]);
            }
        }
    }
}

void gd_mul_rows_s8(const gd_mul_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const + (size_t)r->row_begin * (size_t)p->input1_strides[1] : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const + (size_t)r->row_begin * (size_t)p->input2_strides[1] : input2;
    int32_t y, x, c;
    for (y = 0; y < r->row_end - r->row_begin; ++y) {
        for (x = 0; x < r->width; ++x) {
            for (c = 0; c < r->channels; ++c) {
                const int32_t acc = ((int32_t)x1[operand_at(p->input1_strides, y, x, c)] + p->input1_offset) *
                                    ((int32_t)x2[operand_at(p->input2_strides, y, x, c)] + p->input2_offset);
                const int32_t v = gd_requantize(gd_shl(acc, p->left_shift), p->output_multiplier, p->output_shift) + p->output_offset;
                output[out_at(r, y, x, c)] = (int8_t)gd_clamp(v, p->activation_min, p->activation_max);
            }
        }
    }
}

void gd_minmax_rows_s8(const gd_minmax_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const + (size_t)r->row_begin * (size_t)p->input1_strides[1] : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const + (size_t)r->row_begin * (size_t)p->input2_strides[1] : input2;
    int32_t y, x, c;
    for (y = 0; y < r->row_end - r->row_begin; ++y) {
        for (x = 0; x < r->width; ++x) {
            for (c = 0; c < r->channels; ++c) {
                const int32_t v1 = gd_requant_one(p->input1, x1[operand_at(p->input1_strides, y, x, c)]);
                const int32_t v2 = gd_requant_one(p->input2, x2[operand_at(p->input2_strides, y, x, c)]);
                output[out_at(r, y, x, c)] = (int8_t)(p->is_max ? (v1 > v2 ? v1 : v2) : (v1 < v2 ? v1 : v2));
            }
        }
    }
}

/* Concat over channels: per pixel, input k contributes inner[k] channels (its own C). A constant
 * input is a whole tensor: its band starts at row row_begin. */
void gd_concat_rows_s8(const gd_concat_params_t *p, const gd_rows_t *r, const int8_t *const *inputs, int8_t *output)
{
    const size_t pixels = (size_t)(r->row_end - r->row_begin) * (size_t)r->width;
    size_t o;
    int32_t k, offset = 0;
    for (k = 0; k < p->num_inputs; ++k) {
        const size_t inner = (size_t)p->inner[k];
        const int8_t *in = (p->input_consts[k] != NULL)
                               ? p->input_consts[k] + (size_t)r->row_begin * (size_t)r->width * inner : inputs[k];
        for (o = 0; o < pixels; ++o) {
            gd_requant_s8(&p->inputs[k], in + o * inner, output + o * (size_t)p->out_inner + (size_t)offset, p->inner[k]);
        }
        offset += p->inner[k];
    }
}

/* Softmax / L2 normalisation over the channels: one contiguous vector per pixel. */
void gd_softmax_rows_s8(const gd_softmax_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const size_t pixels = (size_t)(r->row_end - r->row_begin) * (size_t)r->width;
    size_t o;
    for (o = 0; o < pixels; ++o) {
        gd_softmax_vector_s8(p, input + o * (size_t)r->channels, 1, output + o * (size_t)r->channels, 1);
    }
}

void gd_l2norm_rows_s8(const gd_l2norm_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const size_t pixels = (size_t)(r->row_end - r->row_begin) * (size_t)r->width;
    size_t o;
    for (o = 0; o < pixels; ++o) {
        gd_l2norm_vector_s8(p, input + o * (size_t)r->channels, 1, output + o * (size_t)r->channels, 1);
    }
}

void gd_slice_rows_s8(const gd_slice_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    int32_t y, x, c;
    for (y = 0; y < r->row_end - r->row_begin; ++y) {
        const int8_t *row = input + (size_t)y * (size_t)p->in_w * (size_t)p->in_c;
        for (x = 0; x < r->width; ++x) {
            const int8_t *px = row + (size_t)(p->x0 + x * p->x_step) * (size_t)p->in_c;
            if (p->c_step == 1) {
                gd_copy_s8(px + p->c0, output + out_at(r, y, x, 0), r->channels);
                continue;
            }
            for (c = 0; c < r->channels; ++c) {
                output[out_at(r, y, x, c)] = px[p->c0 + c * p->c_step];
            }
        }
    }
}

/* Constant Pad of H and W of an NHWC tensor on row bands: the maps are per stored dimension
 * (N, H, W, C; -1 = padding); output row y reads input row index[H][y] (`input` at row
 * band->in_row0). */
void gd_pad_rows_s8(const gd_pad_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output)
{
    const int32_t *ih = p->index + p->out_shape[0], *iw = ih + p->out_shape[1], *ic = iw + p->out_shape[2];
    const int32_t out_w = p->out_shape[2], out_c = p->out_shape[3];
    int32_t y, x, c, lo, n;
    const int runs = p->in_strides[3] == 1 && gd_pad_run(ic, out_c, &lo, &n);
    for (y = band->row_begin; y < band->row_end; ++y) {
        int8_t *out = output + (size_t)(y - band->row_begin) * (size_t)out_w * (size_t)out_c;
        for (x = 0; x < out_w; ++x) {
            if (runs) {   /* the pixel's channels: pad values, one copy, pad values */
                const int inside = ih[y] >= 0 && iw[x] >= 0;
                gd_pad_line(inside ? input + (ih[y] - band->in_row0) * p->in_strides[1] + iw[x] * p->in_strides[2] : NULL,
                            out + (size_t)x * (size_t)out_c, lo, inside ? n : 0, out_c, p->pad_value);
                continue;
            }
            for (c = 0; c < out_c; ++c) {
                int8_t v = (int8_t)p->pad_value;
                if (ih[y] >= 0 && iw[x] >= 0 && ic[c] >= 0) {
                    v = input[(ih[y] - band->in_row0) * p->in_strides[1] + iw[x] * p->in_strides[2] + ic[c] * p->in_strides[3]];
                }
                out[(size_t)x * (size_t)out_c + (size_t)c] = v;
            }
        }
    }
}
