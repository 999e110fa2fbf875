/* gd_prefix.h - the kernel functions of model "tiny" under its own names, so that
 * several models link into one program. Generated file: included first by every kernel file. */
#ifndef TINY_GD_PREFIX_H
#define TINY_GD_PREFIX_H

#define gd_add_flat_s8 tiny_gd_add_flat_s8
#define gd_add_s8 tiny_gd_add_s8
#define gd_avgpool_s8 tiny_gd_avgpool_s8
#define gd_concat_s8 tiny_gd_concat_s8
#define gd_conv_s8 tiny_gd_conv_s8
#define gd_copy_s8 tiny_gd_copy_s8
#define gd_depth_to_space_s8 tiny_gd_depth_to_space_s8
#define gd_fully_connected_s8 tiny_gd_fully_connected_s8
#define gd_gather_s8 tiny_gd_gather_s8
#define gd_global_pool_s8 tiny_gd_global_pool_s8
#define gd_kp_describe tiny_gd_kp_describe
#define gd_kp_detect tiny_gd_kp_detect
#define gd_kp_ema tiny_gd_kp_ema
#define gd_kp_top_pixel_mean tiny_gd_kp_top_pixel_mean
#define gd_l2norm_s8 tiny_gd_l2norm_s8
#define gd_l2norm_vector_s8 tiny_gd_l2norm_vector_s8
#define gd_lut_s8 tiny_gd_lut_s8
#define gd_maxpool_s8 tiny_gd_maxpool_s8
#define gd_minmax_s8 tiny_gd_minmax_s8
#define gd_mul_s8 tiny_gd_mul_s8
#define gd_pad_line tiny_gd_pad_line
#define gd_pad_run tiny_gd_pad_run
#define gd_pad_s8 tiny_gd_pad_s8
#define gd_reduce_s8 tiny_gd_reduce_s8
#define gd_requant_s8 tiny_gd_requant_s8
#define gd_softmax_s8 tiny_gd_softmax_s8
#define gd_softmax_vector_s8 tiny_gd_softmax_vector_s8

#endif /* TINY_GD_PREFIX_H */
