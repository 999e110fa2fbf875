/* gd_kernels.h - the gideon-deploy int8 kernel library: one params struct per kernel family.
 *
 * Field names are those of the integer-only params dataclasses in gideon_deploy/intparams.py
 * (tests/codegen/test_struct_sync.py checks it); string fields of a dataclass (kind, mode)
 * select the C function in Python and have no field here, an Optional array is a NULL
 * pointer, an Optional nested params struct a NULL pointer. Geometry fields (in_c, in_h, ...)
 * come from the IR shapes. Layout (gideon_deploy/layout.py): a 4-D tensor of IR shape
 * (N, C, H, W) is stored NHWC (batch 1), channels innermost, so a band of image rows is one
 * contiguous block; tensors of other ranks are stored row-major as in the IR. Geometry
 * fields keep the IR names (in_c, in_h, in_w, ...); 4-D shape/stride arrays (out_shape,
 * *_strides) are in stored order. Each kernel is one readable loop nest in TFLite Micro's
 * reference style; the int8 interpreter (gideon_deploy/interp/int8.py) is the
 * specification they match bit for bit.
 */
#ifndef GD_KERNELS_H
#define GD_KERNELS_H

#include "gd_common.h"

/* Windowed kernels (conv, pools, Pad of H/W, DepthToSpace) on row bands: output rows
 * [row_begin, row_end) are computed; `input` points at input row in_row0 (the first row of
 * the window the band reads: the rows before it need not exist) and `output` at output row
 * row_begin. A whole tensor is the band {0, out_h, 0}. */
typedef struct {
    int32_t row_begin, row_end;  /* output rows computed: [row_begin, row_end) */
    int32_t in_row0;             /* the input row that `input` points at */
} gd_band_t;

/* Row-band execution of the row-local ops that are not windows (element-wise, over channels):
 * output rows [row_begin, row_end) of a tensor of IR shape (1, channels, height, width);
 * every row input and the output point at their row row_begin, an input broadcast along H
 * (height 1) at its only row. */
typedef struct {
    int32_t row_begin, row_end;
    int32_t channels, height, width;   /* of the output */
} gd_rows_t;

/* RequantParams: y = clamp(requantize(x + input_offset, multiplier, shift) + output_offset). */
typedef struct {
    int32_t input_offset, left_shift, output_offset, multiplier, shift, activation_min, activation_max;
    int32_t identity;  /* scales and zero points equal: a copy */
} gd_requant_params_t;

/* One value through a RequantParams (NULL or identity: unchanged). */
static inline int32_t gd_requant_one(const gd_requant_params_t *p, int32_t x)
{
    int32_t v;
    if (p == NULL || p->identity) {
        return x;
    }
    v = gd_requantize(gd_shl(x + p->input_offset, p->left_shift), p->multiplier, p->shift) + p->output_offset;
    return gd_clamp(v, p->activation_min, p->activation_max);
}

/* ConvParams (kinds conv and depthwise; Affine arrives as a depthwise 1x1). */
typedef struct {
    int32_t in_c, in_h, in_w, out_c, out_h, out_w, kernel_h, kernel_w;
    int32_t stride_h, stride_w, dilation_h, dilation_w;
    int32_t pad_top, pad_left, pad_bottom, pad_right;
    int32_t groups, depth_multiplier, output_pad_h, output_pad_w;
    int32_t input_offset, output_offset, activation_min, activation_max;
    const int8_t *weights;             /* OHWI: [out_c][kernel_h][kernel_w][in_c/groups] */
    const int32_t *bias;               /* [out_c], scale s_in * s_w[oc] */
    const int32_t *output_multiplier;  /* [out_c] */
    const int32_t *output_shift;       /* [out_c] */
} gd_conv_params_t;

/* AddParams (Add, Sub) with 4-D broadcasting over the stored order (out_shape): element strides
 * per input, 0 where broadcast. */
typedef struct {
    int32_t out_shape[4], input1_strides[4], input2_strides[4];
    int32_t subtract, left_shift;
    int32_t input1_offset, input1_multiplier, input1_shift;
    int32_t input2_offset, input2_multiplier, input2_shift;
    int32_t output_offset, output_multiplier, output_shift, activation_min, activation_max;
    const int8_t *input1_const, *input2_const;  /* constant operand, or NULL */
} gd_add_params_t;

typedef struct {
    int32_t out_shape[4], input1_strides[4], input2_strides[4];
    int32_t left_shift, input1_offset, input2_offset;
    int32_t output_offset, output_multiplier, output_shift, activation_min, activation_max;
    const int8_t *input1_const, *input2_const;
} gd_mul_params_t;

/* One Add/Sub element. */
static inline int8_t gd_add_one(const gd_add_params_t *p, int32_t x1, int32_t x2)
{
    const int32_t a1 = gd_requantize(gd_shl(x1 + p->input1_offset, p->left_shift), p->input1_multiplier, p->input1_shift);
    const int32_t a2 = gd_requantize(gd_shl(x2 + p->input2_offset, p->left_shift), p->input2_multiplier, p->input2_shift);
    const int32_t raw = p->subtract ? (a1 - a2) : (a1 + a2);
    const int32_t y = gd_requantize(raw, p->output_multiplier, p->output_shift) + p->output_offset;
    return (int8_t)gd_clamp(y, p->activation_min, p->activation_max);
}

/* MinMaxParams: both operands requantized to the output grid, then max (is_max) or min. */
typedef struct {
    int32_t out_shape[4], input1_strides[4], input2_strides[4];
    int32_t is_max;
    const gd_requant_params_t *input1, *input2;
    const int8_t *input1_const, *input2_const;
} gd_minmax_params_t;

/* ConcatParams: per input the requant to the output scale; outer / inner element counts. */
typedef struct {
    int32_t axis, num_inputs, outer, out_inner;
    const int32_t *inner;                /* [num_inputs]: elements per outer index */
    const gd_requant_params_t *inputs;   /* [num_inputs] */
    const int8_t *const *input_consts;   /* [num_inputs], NULL entries for run-time inputs */
    int32_t activation_min, activation_max;  /* already applied by each input's requant */
} gd_concat_params_t;

/* PoolParams (MaxPool, AveragePool). */
typedef struct {
    int32_t channels, in_h, in_w, out_h, out_w;
    int32_t kernel_h, kernel_w, stride_h, stride_w, dilation_h, dilation_w;
    int32_t pad_top, pad_left, pad_bottom, pad_right, count_include_pad, left_shift;
    int32_t input_offset, output_offset, activation_min, activation_max;
    const gd_requant_params_t *requant;  /* max pool's rescale, or NULL */
    const int32_t *count_multiplier;     /* average: [kernel_h*kernel_w + 1] by divisor, or NULL */
    const int32_t *count_shift;
} gd_pool_params_t;

typedef struct {
    int32_t channels, count, left_shift;
    int32_t input_offset, output_offset, multiplier, shift, activation_min, activation_max;
} gd_global_pool_params_t;

/* ResizeParams (H and W of a 4-D tensor, stored NHWC); linear weights in Q(weight_bits). */
typedef struct {
    int32_t channels, in_h, in_w, out_h, out_w;
    int32_t left_shift, input_offset, output_offset, multiplier, shift, activation_min, activation_max;
    int32_t weight_bits;
    const int32_t *index0_h, *index1_h, *weight1_h;  /* [out_h] */
    const int32_t *index0_w, *index1_w, *weight1_w;  /* [out_w] */
    const gd_requant_params_t *requant;              /* nearest: the rescale, or NULL */
} gd_resize_params_t;

/* LutParams: y = table[x + table_offset], one table of 256 per channel when channel_axis >= 0. */
typedef struct {
    int32_t channels, inner;  /* per-channel tables: element i has channel (i / inner) % channels */
    const int8_t *table;
    int32_t table_offset, channel_axis;
} gd_lut_params_t;

typedef struct {
    int32_t outer, axis_size, inner;
    int32_t axis;
    const int32_t *exp_table;  /* [256], by max - x */
    int32_t exp_bits, inv_output_scale, inv_scale_bits;
    int32_t inv_norm, recip_shift;  /* the per-vector reciprocal (gd_reciprocal) */
    int32_t output_offset, activation_min, activation_max;
} gd_softmax_params_t;

typedef struct {
    int32_t outer, axis_size, inner;
    int32_t axis, input_offset, min_norm, norm_frac_bits, inv_output_scale, inv_scale_bits;
    int32_t inv_norm, recip_shift;  /* the per-vector reciprocal (gd_reciprocal) */
    int32_t output_offset, activation_min, activation_max;
} gd_l2norm_params_t;

/* ReduceParams over the stored 4-D view of the input: axes[i] = 1 where dimension i is reduced
 * (the dataclass lists the axes; Python turns them into this mask); the result for kept index
 * (a, b, c, d) goes to output[a*out_strides[0] + ... + d*out_strides[3]]. */
typedef struct {
    int32_t in_shape[4], axes[4], out_strides[4];
    int32_t keepdims, count, is_max, is_min, left_shift;
    int32_t input_offset, output_offset, multiplier, shift, activation_min, activation_max;
} gd_reduce_params_t;

/* Every MoveParams kind but depth_to_space lowers (in Python) to strided gathers:
 * y[out_start + a*o0 + b*o1 + c*o2 + d*o3] = x[start + a*s0 + b*s1 + c*s2 + d*s3]. */
typedef struct {
    int32_t out_shape[4], in_strides[4], start, out_strides[4], out_start;
} gd_gather_params_t;

/* A Slice of channels and columns only (row-local):
 * y[h][x][c] = x[h][x0 + x*x_step][c0 + c*c_step] (NHWC), in_w x in_c per input row. */
typedef struct {
    int32_t c0, c_step, x0, x_step, in_w, in_c;
} gd_slice_params_t;

/* Pad (constant, edge, reflect; negative pads crop): per output dimension (stored order) a source
 * index, -1 for a padded position (Python computes the maps from the ONNX pads and mode). */
typedef struct {
    int32_t out_shape[4], in_strides[4];
    const int32_t *index;  /* out_shape[0] + .. + out_shape[3] entries, dimension after dimension */
    int32_t pad_value;
} gd_pad_params_t;

typedef struct {
    int32_t out_c, in_h, in_w, blocksize, crd;  /* crd: mode CRD (else DCR, ONNX's default) */
} gd_depth_to_space_params_t;

void gd_conv_s8(const gd_conv_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output);
void gd_fully_connected_s8(const gd_conv_params_t *p, const int8_t *input, int8_t *output);
void gd_add_s8(const gd_add_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_add_flat_s8(const gd_add_params_t *p, const int8_t *x1, const int8_t *x2, int8_t *output, int32_t count);
void gd_mul_s8(const gd_mul_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_minmax_s8(const gd_minmax_params_t *p, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_concat_s8(const gd_concat_params_t *p, const int8_t *const *inputs, int8_t *output);
void gd_maxpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output);
void gd_avgpool_s8(const gd_pool_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output);
void gd_global_pool_s8(const gd_global_pool_params_t *p, int32_t is_max, const int8_t *input, int8_t *output);
void gd_resize_linear_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output);
void gd_resize_nearest_s8(const gd_resize_params_t *p, const int8_t *input, int8_t *output);
void gd_lut_s8(const gd_lut_params_t *p, const int8_t *input, int8_t *output, int32_t count);
void gd_softmax_s8(const gd_softmax_params_t *p, const int8_t *input, int8_t *output);
void gd_l2norm_s8(const gd_l2norm_params_t *p, const int8_t *input, int8_t *output);
void gd_softmax_vector_s8(const gd_softmax_params_t *p, const int8_t *input, size_t in_stride, int8_t *output,
                          size_t out_stride);
void gd_l2norm_vector_s8(const gd_l2norm_params_t *p, const int8_t *input, size_t in_stride, int8_t *output,
                         size_t out_stride);
void gd_reduce_s8(const gd_reduce_params_t *p, const int8_t *input, int8_t *output);
void gd_requant_s8(const gd_requant_params_t *p, const int8_t *input, int8_t *output, int32_t count);
void gd_copy_s8(const int8_t *input, int8_t *output, int32_t count);
int32_t gd_pad_run(const int32_t *index, int32_t size, int32_t *lo, int32_t *n);
void gd_pad_line(const int8_t *src, int8_t *out, int32_t lo, int32_t n, int32_t size, int32_t value);
void gd_gather_s8(const gd_gather_params_t *p, const int8_t *input, int8_t *output);
void gd_depth_to_space_s8(const gd_depth_to_space_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output);
void gd_pad_s8(const gd_pad_params_t *p, const int8_t *input, int8_t *output);
void gd_pad_rows_s8(const gd_pad_params_t *p, const gd_band_t *band, const int8_t *input, int8_t *output);

/* The same kernels on row bands (tiled segments), see gd_rows_t. Table lookups and rescales
 * (gd_lut_s8, gd_requant_s8) run on a band as on a whole tensor, with the band's count. */
void gd_add_rows_s8(const gd_add_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_mul_rows_s8(const gd_mul_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_minmax_rows_s8(const gd_minmax_params_t *p, const gd_rows_t *r, const int8_t *input1, const int8_t *input2, int8_t *output);
void gd_concat_rows_s8(const gd_concat_params_t *p, const gd_rows_t *r, const int8_t *const *inputs, int8_t *output);
void gd_softmax_rows_s8(const gd_softmax_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output);
void gd_l2norm_rows_s8(const gd_l2norm_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output);
void gd_slice_rows_s8(const gd_slice_params_t *p, const gd_rows_t *r, const int8_t *input, int8_t *output);

#endif /* GD_KERNELS_H */
