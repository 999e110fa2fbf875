/* tiny.h - public API of the generated model "tiny" (gideon-deploy 0.1.0).
 * Generated file: do not edit; regenerate with `gideon-deploy compile`.
 *
 * Usage: tiny_init() once; per frame write the quantized input into
 * tiny_input(i) (q = clamp(round(x / scale) + zero_point)), call tiny_run() and read
 * tiny_output(i) (x = scale * (q - zero_point)). No allocation: the arenas are static, one per memory pool.
 * Inputs and outputs have bytes of their own: no intermediate tensor reuses them, so the next input may be written (e.g. by DMA) while the outputs are read.
 * Weights: const, in flash (.rodata).
 * Layout: a 4-D tensor of shape N x C x H x W (the ONNX shape, TINY_*_SHAPE) is stored NHWC
 * (channels innermost, TINY_*_LAYOUT); other ranks row-major as in ONNX.
 */
#ifndef TINY_H
#define TINY_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TINY_MODEL_NAME "tiny"
#define TINY_KERNELS "portable" /* the kernel back end: portable or cmsis-nn */
#define TINY_NUM_INPUTS 1
#define TINY_NUM_OUTPUTS 2
#define TINY_NUM_LAYERS 9
/* input 0: image int8[1x2x16x24], stored NHWC as [1x16x24x2] */
#define TINY_INPUT0_SIZE 768
#define TINY_INPUT0_LAYOUT "NHWC"
#define TINY_INPUT0_SHAPE { 1, 2, 16, 24 }
#define TINY_INPUT0_SCALE 0.00391961308196187f
#define TINY_INPUT0_ZERO_POINT -128
/* output 0: score int8[1x1x16x24], stored NHWC as [1x16x24x1] */
#define TINY_OUTPUT0_SIZE 384
#define TINY_OUTPUT0_LAYOUT "NHWC"
#define TINY_OUTPUT0_SHAPE { 1, 1, 16, 24 }
#define TINY_OUTPUT0_SCALE 0.002083790022879839f
#define TINY_OUTPUT0_ZERO_POINT -128
/* output 1: desc int8[1x4x8x12], stored NHWC as [1x8x12x4] */
#define TINY_OUTPUT1_SIZE 384
#define TINY_OUTPUT1_LAYOUT "NHWC"
#define TINY_OUTPUT1_SHAPE { 1, 4, 8, 12 }
#define TINY_OUTPUT1_SCALE 0.007278142962604761f
#define TINY_OUTPUT1_ZERO_POINT -10
#define TINY_INPUT_SIZES { 768 }
#define TINY_OUTPUT_SIZES { 384, 384 }

/* Arena bytes per memory pool (exactly the plan's activation high-water mark). */
#define TINY_ARENA_NPURAM_SIZE 5760

/* Keypoint post-processing (gd_keypoints.h: tiny_gd_kp_*) on the outputs, as gideon_deploy/eval/keypoints.py. */
#define TINY_KP_ENABLED 1
#define TINY_KP_HEAT_OUTPUT 0
#define TINY_KP_HEIGHT 16
#define TINY_KP_WIDTH 24
#define TINY_KP_OFFSET 0
#define TINY_KP_RADIUS 4
#define TINY_KP_BORDER 4
#define TINY_KP_TOP_K 256
#define TINY_KP_ADAPTIVE 0
#define TINY_KP_ADAPTIVE_K 6
#define TINY_KP_THRESHOLD_LEVEL 3 /* score 0.005 */
#define TINY_KP_DESC_OUTPUT 1
#define TINY_KP_DESC_D 4
#define TINY_KP_DESC_HC 8
#define TINY_KP_DESC_WC 12
#define TINY_KP_DESC_CELL 2
#define TINY_KP_DESC_ZERO_POINT -10

#define TINY_ERROR_KERNEL (-100000)  /* a library kernel returned an error status */
#define TINY_ERROR_SCRATCH (-100001) /* debug builds: a kernel asked for more scratch than planned */

int tiny_init(void);                   /* 0 on success */
int tiny_run(void);                    /* 0 on success; debug builds: -(layer + 1) on a guard fault; TINY_ERROR_* */
int8_t *tiny_input(int index);         /* NULL for a bad index */
const int8_t *tiny_output(int index);  /* NULL for a bad index */
const char *tiny_input_name(int index);
const char *tiny_output_name(int index);

#ifdef GD_PROFILE
/* Supplied by the application: called with -1 when tiny_run starts and with k after step k. */
void tiny_profile_mark(int step);
#endif

#ifdef GD_LAYER_DUMP
/* Supplied by the application: called after every layer whose output exists whole. */
void tiny_layer_dump(int layer, const char *tensor, const int8_t *data, int32_t count);
#endif

#ifdef __cplusplus
}
#endif

#endif /* TINY_H */
