/* gd_kernels.h - the gideon-deploy int8 kernel library: one params struct per kernel family.
 *
 * Field names follow the integer-only params dataclasses of gideon_deploy/intparams.py (a
 * test checks that they agree); geometry fields (in_c, in_h, ...) come from the IR shapes.
 * Layout is NCHW with batch 1, as in the IR. Every kernel is one readable loop nest in TFLite
 * Micro's reference style; the int8 interpreter (gideon_deploy/interp/int8.py) is the
 * specification they match bit for bit.
 */
#ifndef GD_KERNELS_H
#define GD_KERNELS_H

#include "gd_common.h"

/* Which output rows a call computes and which rows its buffers hold (row bands / tiles). */
typedef struct {
    int32_t row_begin, row_end;  /* output rows computed: [row_begin, row_end) */
    int32_t in_row0, in_rows;    /* the input buffer holds rows in_row0 .. in_row0+in_rows-1 */
    int32_t out_row0, out_rows;  /* the output buffer likewise */
} gd_band_t;

typedef struct {
    int32_t in_c, in_h, in_w, out_c, out_h, out_w;
    int32_t kernel_h, kernel_w, stride_h, stride_w, pad_top, pad_left, dilation_h, dilation_w;
    int32_t groups;
    int32_t input_offset, output_offset, act_min, act_max;
    const int8_t *weights;             /* [out_c][in_c/groups][kernel_h][kernel_w] */
    const int32_t *bias;               /* [out_c], scale s_in * s_w[oc] */
    const int32_t *output_multiplier;  /* [out_c] */
    const int32_t *output_shift;       /* [out_c] */
} gd_conv2d_params_t;

typedef struct {
    int32_t channels, in_h, in_w, out_h, out_w;
    int32_t kernel_h, kernel_w, stride_h, stride_w, pad_top, pad_left, dilation_h, dilation_w;
} gd_maxpool_params_t;

typedef struct {
    const int8_t *table;  /* [256], indexed by x + 128 */
} gd_lut_params_t;

typedef struct {
    int32_t input_offset, multiplier, shift, output_offset, act_min, act_max;
} gd_requant_params_t;

typedef struct {
    int32_t out_shape[4];
    int32_t in_strides[4];
    int32_t start;
} gd_gather4d_params_t;

typedef struct {
    int32_t out_c, in_h, in_w, blocksize, crd;
} gd_depth_to_space_params_t;

void gd_conv2d_s8(const gd_conv2d_params_t *p, const gd_band_t *band, const int8_t *input,
                  int8_t *output);
void gd_maxpool_s8(const gd_maxpool_params_t *p, const gd_band_t *band, const int8_t *input,
                   int8_t *output);
void gd_lut_s8(const gd_lut_params_t *p, const int8_t *input, int8_t *output, int32_t count);
void gd_requant_copy_s8(const gd_requant_params_t *p, const int8_t *input, int8_t *output,
                        int32_t count);
void gd_copy_s8(const int8_t *input, int8_t *output, int32_t count);
void gd_gather4d_s8(const gd_gather4d_params_t *p, const int8_t *input, int8_t *output);
void gd_depth_to_space_s8(const gd_depth_to_space_params_t *p, const int8_t *input, int8_t *output);

#endif /* GD_KERNELS_H */
