/* gd_rows_s8.c - row-band versions of the element-wise and channel kernels (tiled segments).
 *
 * Each computes output rows [r->row_begin, r->row_end) exactly as its whole-tensor twin
 * (same per-element arithmetic, shared through the static helpers below or gd_common.h);
 * only the addressing differs: element (c, y, x) of a buffer holding `rows` rows lives at
 * (c * rows + y % rows) * width + x. Broadcast operands (element strides 0 along C, H or W,
 * from the whole-tensor params) are read at channel 0, row 0 or column 0.
 */
#include "gd_kernels.h"

/* Offset of (c, y, x) in operand k of a binary op with whole-tensor element strides s. */
static size_t operand_at(const int32_t *s, int32_t rows, int32_t c, int32_t y, int32_t x)
{
    const int32_t row = (s[2] != 0) ? (y % rows) : 0;
    const int32_t cstride = (s[2] != 0) ? ((s[1] != 0) ? rows * s[2] : 0) : s[1];
    return (size_t)c * (size_t)cstride + (size_t)row * (size_t)s[2] + (size_t)x * (size_t)s[3];
}

static size_t out_at(const gd_rows_t *r, int32_t c, int32_t y, int32_t x)
{
    return ((size_t)c * (size_t)r->out_rows + (size_t)(y % r->out_rows)) * (size_t)r->width + (size_t)x;
}

void gd_add_rows_s8(const gd_add_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            for (x = 0; x < r->width; ++x) {
                const int32_t v1 = gd_shl((int32_t)x1[operand_at(p->input1_strides, r->in_rows[0], c, y, x)] + p->input1_offset, p->left_shift);
                const int32_t v2 = gd_shl((int32_t)x2[operand_at(p->input2_strides, r->in_rows[1], c, y, x)] + p->input2_offset, p->left_shift);
                const int32_t a1 = gd_requantize(v1, p->input1_multiplier, p->input1_shift);
                const int32_t a2 = gd_requantize(v2, p->input2_multiplier, p->input2_shift);
                const int32_t raw = p->subtract ? (a1 - a2) : (a1 + a2);
                const int32_t v = gd_requantize(raw, p->output_multiplier, p->output_shift) + p->output_offset;
                output[out_at(r, c, y, x)] = (int8_t)gd_clamp(v, p->activation_min, p->activation_max);
            }
        }
    }
}

void gd_mul_rows_s8(const gd_mul_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            for (x = 0; x < r->width; ++x) {
                const int32_t acc = ((int32_t)x1[operand_at(p->input1_strides, r->in_rows[0], c, y, x)] + p->input1_offset) *
                                    ((int32_t)x2[operand_at(p->input2_strides, r->in_rows[1], c, y, x)] + p->input2_offset);
                const int32_t v = gd_requantize(gd_shl(acc, p->left_shift), p->output_multiplier, p->output_shift) + p->output_offset;
                output[out_at(r, c, y, x)] = (int8_t)gd_clamp(v, p->activation_min, p->activation_max);
            }
        }
    }
}

void gd_minmax_rows_s8(const gd_minmax_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output)
{
    const int8_t *x1 = (p->input1_const != NULL) ? p->input1_const : input1;
    const int8_t *x2 = (p->input2_const != NULL) ? p->input2_const : input2;
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            for (x = 0; x < r->width; ++x) {
                const int32_t v1 = gd_requant_one(p->input1, x1[operand_at(p->input1_strides, r->in_rows[0], c, y, x)]);
                const int32_t v2 = gd_requant_one(p->input2, x2[operand_at(p->input2_strides, r->in_rows[1], c, y, x)]);
                output[out_at(r, c, y, x)] = (int8_t)(p->is_max ? (v1 > v2 ? v1 : v2) : (v1 < v2 ? v1 : v2));
            }
        }
    }
}

void gd_lut_rows_s8(const gd_lut_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        const int8_t *table = p->table + ((p->channel_axis >= 0) ? (size_t)c * 256u : 0u);
        for (y = r->row_begin; y < r->row_end; ++y) {
            const int8_t *in = input + ((size_t)c * (size_t)r->in_rows[0] + (size_t)(y % r->in_rows[0])) * (size_t)r->width;
            for (x = 0; x < r->width; ++x) {
                output[out_at(r, c, y, x)] = table[(int32_t)in[x] + p->table_offset];
            }
        }
    }
}

void gd_requant_rows_s8(const gd_requant_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            const int8_t *in = input + ((size_t)c * (size_t)r->in_rows[0] + (size_t)(y % r->in_rows[0])) * (size_t)r->width;
            for (x = 0; x < r->width; ++x) {
                output[out_at(r, c, y, x)] = (int8_t)gd_requant_one(p, in[x]);
            }
        }
    }
}

/* Concat over channels (axis 1): input k has inner[k] / (height * width) channels. */
void gd_concat_rows_s8(const gd_concat_params_t *p, const gd_rows_t *r, const int8_t *const *inputs, int8_t *output)
{
    int32_t k, c, y, x, c_out = 0;
    for (k = 0; k < p->num_inputs; ++k) {
        const int32_t channels = p->inner[k] / (r->height * r->width);
        const int8_t *in = (p->input_consts[k] != NULL) ? p->input_consts[k] : inputs[k];
        const int32_t rows = (p->input_consts[k] != NULL) ? r->height : r->in_rows[k];
        for (c = 0; c < channels; ++c) {
            for (y = r->row_begin; y < r->row_end; ++y) {
                const int8_t *row = in + ((size_t)c * (size_t)rows + (size_t)(y % rows)) * (size_t)r->width;
                for (x = 0; x < r->width; ++x) {
                    output[out_at(r, c_out + c, y, x)] = (int8_t)gd_requant_one(&p->inputs[k], row[x]);
                }
            }
        }
        c_out += channels;
    }
}

void gd_softmax_rows_s8(const gd_softmax_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const size_t in_stride = (size_t)r->in_rows[0] * (size_t)r->width;
    const size_t out_stride = (size_t)r->out_rows * (size_t)r->width;
    int32_t y, x;
    for (y = r->row_begin; y < r->row_end; ++y) {
        for (x = 0; x < r->width; ++x) {
            const size_t in_base = (size_t)(y % r->in_rows[0]) * (size_t)r->width + (size_t)x;
            gd_softmax_vector_s8(p, input + in_base, in_stride, output + out_at(r, 0, y, x), out_stride);
        }
    }
}

void gd_l2norm_rows_s8(const gd_l2norm_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const size_t in_stride = (size_t)r->in_rows[0] * (size_t)r->width;
    const size_t out_stride = (size_t)r->out_rows * (size_t)r->width;
    int32_t y, x;
    for (y = r->row_begin; y < r->row_end; ++y) {
        for (x = 0; x < r->width; ++x) {
            const size_t in_base = (size_t)(y % r->in_rows[0]) * (size_t)r->width + (size_t)x;
            gd_l2norm_vector_s8(p, input + in_base, in_stride, output + out_at(r, 0, y, x), out_stride);
        }
    }
}

void gd_depth_to_space_rows_s8(const gd_depth_to_space_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const int32_t b = p->blocksize;
    int32_t c, y, x;
    for (c = 0; c < p->out_c; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            for (x = 0; x < r->width; ++x) {
                const int32_t by = y % b, bx = x % b;
                const int32_t ic = p->crd ? ((c * b + by) * b + bx) : ((by * b + bx) * p->out_c + c);
                output[out_at(r, c, y, x)] =
                    input[((size_t)ic * (size_t)r->in_rows[0] + (size_t)((y / b) % r->in_rows[0])) * (size_t)p->in_w + (size_t)(x / b)];
            }
        }
    }
}

void gd_slice_rows_s8(const gd_slice_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        const size_t ic = (size_t)(p->c0 + c * p->c_step);
        for (y = r->row_begin; y < r->row_end; ++y) {
            const int8_t *row = input + (ic * (size_t)r->in_rows[0] + (size_t)(y % r->in_rows[0])) * (size_t)p->in_w;
            for (x = 0; x < r->width; ++x) {
                output[out_at(r, c, y, x)] = row[p->x0 + x * p->x_step];
            }
        }
    }
}

/* Constant Pad of a batch-1 NCHW tensor on row bands: the row map is index[H] (-1 = padding). */
void gd_pad_rows_s8(const gd_pad_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output)
{
    const int32_t *i1 = p->index + p->out_shape[0], *i2 = i1 + p->out_shape[1], *i3 = i2 + p->out_shape[2];
    const int32_t in_w = p->in_strides[2];
    int32_t c, y, x;
    for (c = 0; c < r->channels; ++c) {
        for (y = r->row_begin; y < r->row_end; ++y) {
            for (x = 0; x < r->width; ++x) {
                int8_t v = (int8_t)p->pad_value;
                if (i1[c] >= 0 && i2[y] >= 0 && i3[x] >= 0) {
                    v = input[((size_t)i1[c] * (size_t)r->in_rows[0] + (size_t)(i2[y] % r->in_rows[0])) * (size_t)in_w + (size_t)i3[x]];
                }
                output[out_at(r, c, y, x)] = v;
            }
        }
    }
}
