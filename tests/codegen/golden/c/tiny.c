/* tiny.c - "tiny" as a sequence of int8 kernel calls following the plan
 * (order, placements). Generated file: do not edit.
 *
 * One static arena per memory pool, sized exactly as the plan says; tensors live at fixed
 * offsets (tiny_memory_map.h), 4-D tensors stored NHWC. No allocation, no VLAs, no recursion.
 * -DGD_DEBUG adds guard words around every arena, checked after every layer;
 * -DGD_LAYER_DUMP calls tiny_layer_dump() after every layer whose output exists whole;
 * -DGD_PROFILE calls tiny_profile_mark(-1) at the start of tiny_run and tiny_profile_mark(k)
 * after step k (the application times the steps; benchmarks/m55_instructions.py does).
 * Every call is a block of its own: the compound literals it passes (bands, CMSIS-NN dims) live
 * only there, so the compiler reuses their stack slots (one frame of tiny_run, not one slot
 * per call).
 */
#include <stddef.h>
#include <string.h>

#include "tiny.h"
#include "tiny_memory_map.h"
#include "gd_section.h"
#include "tiny_weights.h"

#if defined(GD_DEBUG)
#define GD_GUARD_BYTES 64
#define GD_GUARD_VALUE ((int8_t)0x5A)
#else
#define GD_GUARD_BYTES 0
#endif

GD_SECTION(".gd_arena.npuRAM") GD_ALIGNED(16)
static int8_t gd_arena_npuram[TINY_ARENA_NPURAM_BYTES + 2 * GD_GUARD_BYTES];
#define GD_ARENA_BLOCK_NPURAM gd_arena_npuram
#define GD_ARENA_NPURAM (GD_ARENA_BLOCK_NPURAM + GD_GUARD_BYTES)

/* Tensors: arena + offset. */
#define T0 (GD_ARENA_NPURAM + TINY_OFF_T0)
#define T1 (GD_ARENA_NPURAM + TINY_OFF_T1)
#define T2 (GD_ARENA_NPURAM + TINY_OFF_T2)
#define T3 (GD_ARENA_NPURAM + TINY_OFF_T3)
#define T4 (GD_ARENA_NPURAM + TINY_OFF_T4)
#define T5 (GD_ARENA_NPURAM + TINY_OFF_T5)
#define T6 (GD_ARENA_NPURAM + TINY_OFF_T6)
#define T7 (GD_ARENA_NPURAM + TINY_OFF_T7)
#define T8 (GD_ARENA_NPURAM + TINY_OFF_T8)
#define T9 (GD_ARENA_NPURAM + TINY_OFF_T9)

/* Arena-bound checks at compile time: every tensor ends inside its arena. */
typedef char gd_fits_T0[(TINY_OFF_T0 + 768 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T1[(TINY_OFF_T1 + 3072 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T2[(TINY_OFF_T2 + 768 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T3[(TINY_OFF_T3 + 768 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T4[(TINY_OFF_T4 + 384 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T5[(TINY_OFF_T5 + 384 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T6[(TINY_OFF_T6 + 768 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T7[(TINY_OFF_T7 + 768 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T8[(TINY_OFF_T8 + 384 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];
typedef char gd_fits_T9[(TINY_OFF_T9 + 384 <= TINY_ARENA_NPURAM_BYTES) ? 1 : -1];


/* Integer parameters per op (field names = gideon_deploy/intparams.py). */
static const gd_conv_params_t tiny_op0_p = {
    .in_c = 2,
    .in_h = 16,
    .in_w = 24,
    .out_c = 8,
    .out_h = 16,
    .out_w = 24,
    .kernel_h = 3,
    .kernel_w = 3,
    .input_offset = 128,
    .output_offset = -128,
    .output_multiplier = tiny_op0_output_multiplier,
    .output_shift = tiny_op0_output_shift,
    .activation_min = -128,
    .activation_max = 127,
    .weights = tiny_op0_weights,
    .bias = tiny_op0_bias,
    .stride_h = 1,
    .stride_w = 1,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 1,
    .pad_left = 1,
    .pad_bottom = 1,
    .pad_right = 1,
    .depth_multiplier = 1,
    .output_pad_h = 0,
    .output_pad_w = 0,
    .groups = 1,
};
static const gd_requant_params_t tiny_op1_requant = {
    .input_offset = 128,
    .left_shift = 22,
    .output_offset = -128,
    .multiplier = 1073741824,
    .shift = -21,
    .activation_min = -128,
    .activation_max = 127,
    .identity = 1,
};
static const gd_pool_params_t tiny_op1_p = {
    .channels = 8,
    .in_h = 16,
    .in_w = 24,
    .out_h = 8,
    .out_w = 12,
    .kernel_h = 2,
    .kernel_w = 2,
    .stride_h = 2,
    .stride_w = 2,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 0,
    .pad_left = 0,
    .pad_bottom = 0,
    .pad_right = 0,
    .count_include_pad = 0,
    .left_shift = 0,
    .input_offset = 128,
    .output_offset = -128,
    .activation_min = -128,
    .activation_max = 127,
    .requant = &tiny_op1_requant,
    .count_multiplier = NULL,
    .count_shift = NULL,
};
static const gd_conv_params_t tiny_op3_p = {
    .in_c = 8,
    .in_h = 16,
    .in_w = 24,
    .out_c = 1,
    .out_h = 16,
    .out_w = 24,
    .kernel_h = 1,
    .kernel_w = 1,
    .input_offset = 128,
    .output_offset = 113,
    .output_multiplier = tiny_op3_output_multiplier,
    .output_shift = tiny_op3_output_shift,
    .activation_min = -128,
    .activation_max = 127,
    .weights = tiny_op3_weights,
    .bias = tiny_op3_bias,
    .stride_h = 1,
    .stride_w = 1,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 0,
    .pad_left = 0,
    .pad_bottom = 0,
    .pad_right = 0,
    .depth_multiplier = 1,
    .output_pad_h = 0,
    .output_pad_w = 0,
    .groups = 1,
};
static const gd_conv_params_t tiny_op2_p = {
    .in_c = 8,
    .in_h = 8,
    .in_w = 12,
    .out_c = 8,
    .out_h = 8,
    .out_w = 12,
    .kernel_h = 3,
    .kernel_w = 3,
    .input_offset = 128,
    .output_offset = -128,
    .output_multiplier = tiny_op2_output_multiplier,
    .output_shift = tiny_op2_output_shift,
    .activation_min = -128,
    .activation_max = 127,
    .weights = tiny_op2_weights,
    .bias = tiny_op2_bias,
    .stride_h = 1,
    .stride_w = 1,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 1,
    .pad_left = 1,
    .pad_bottom = 1,
    .pad_right = 1,
    .depth_multiplier = 1,
    .output_pad_h = 0,
    .output_pad_w = 0,
    .groups = 1,
};
static const gd_lut_params_t tiny_op4_p = {
    .channels = 1,
    .inner = 384,
    .table = tiny_op4_table,
    .table_offset = 128,
    .channel_axis = -1,
};
static const gd_conv_params_t tiny_op5_p = {
    .in_c = 8,
    .in_h = 8,
    .in_w = 12,
    .out_c = 8,
    .out_h = 8,
    .out_w = 12,
    .kernel_h = 3,
    .kernel_w = 3,
    .input_offset = 128,
    .output_offset = 25,
    .output_multiplier = tiny_op5_output_multiplier,
    .output_shift = tiny_op5_output_shift,
    .activation_min = -128,
    .activation_max = 127,
    .weights = tiny_op5_weights,
    .bias = tiny_op5_bias,
    .stride_h = 1,
    .stride_w = 1,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 1,
    .pad_left = 1,
    .pad_bottom = 1,
    .pad_right = 1,
    .depth_multiplier = 1,
    .output_pad_h = 0,
    .output_pad_w = 0,
    .groups = 8,
};
static const gd_add_params_t tiny_op6_p = {
    .out_shape = {1, 8, 12, 8},
    .input1_strides = {768, 96, 8, 1},
    .input2_strides = {768, 96, 8, 1},
    .subtract = 0,
    .left_shift = 20,
    .input1_offset = -25,
    .input1_multiplier = 1073741824,
    .input1_shift = 0,
    .input2_offset = 128,
    .input2_multiplier = 1807221337,
    .input2_shift = -1,
    .output_offset = -64,
    .output_multiplier = 1493951323,
    .output_shift = -19,
    .activation_min = -128,
    .activation_max = 127,
    .input1_const = NULL,
    .input2_const = NULL,
};
static const gd_conv_params_t tiny_op7_p = {
    .in_c = 8,
    .in_h = 8,
    .in_w = 12,
    .out_c = 4,
    .out_h = 8,
    .out_w = 12,
    .kernel_h = 1,
    .kernel_w = 1,
    .input_offset = 64,
    .output_offset = -35,
    .output_multiplier = tiny_op7_output_multiplier,
    .output_shift = tiny_op7_output_shift,
    .activation_min = -128,
    .activation_max = 127,
    .weights = tiny_op7_weights,
    .bias = tiny_op7_bias,
    .stride_h = 1,
    .stride_w = 1,
    .dilation_h = 1,
    .dilation_w = 1,
    .pad_top = 0,
    .pad_left = 0,
    .pad_bottom = 0,
    .pad_right = 0,
    .depth_multiplier = 1,
    .output_pad_h = 0,
    .output_pad_w = 0,
    .groups = 1,
};
static const gd_l2norm_params_t tiny_op8_p = {
    .outer = 96,
    .axis_size = 4,
    .inner = 1,
    .axis = 1,
    .input_offset = 35,
    .min_norm = 1,
    .norm_frac_bits = 16,
    .inv_output_scale = 9004495,
    .inv_scale_bits = 16,
    .inv_norm = 576287680,
    .recip_shift = 25,
    .output_offset = -10,
    .activation_min = -128,
    .activation_max = 127,
};

static const char *const gd_input_names[TINY_NUM_INPUTS] = { "image" };
static const char *const gd_output_names[TINY_NUM_OUTPUTS] = { "score", "desc" };

#if defined(GD_DEBUG)
static const int32_t gd_arena_bytes[1] = { TINY_ARENA_NPURAM_BYTES };

static int gd_guards_intact(void)
{
    int8_t *const gd_arenas[1] = { GD_ARENA_BLOCK_NPURAM };
    int a, i;
    for (a = 0; a < 1; ++a) {
        for (i = 0; i < GD_GUARD_BYTES; ++i) {
            if (gd_arenas[a][i] != GD_GUARD_VALUE || gd_arenas[a][GD_GUARD_BYTES + gd_arena_bytes[a] + i] != GD_GUARD_VALUE) {
                return 0;
            }
        }
    }
    return 1;
}
#define GD_CHECK_GUARDS(layer) do { if (!gd_guards_intact()) { return -((layer) + 1); } } while (0)
#else
#define GD_CHECK_GUARDS(layer) ((void)0)
#endif

#if defined(GD_PROFILE)
#define GD_MARK(step) tiny_profile_mark(step)
#else
#define GD_MARK(step) ((void)0)
#endif

#if defined(GD_LAYER_DUMP)
#define GD_DUMP(layer, name, data, count) tiny_layer_dump((layer), (name), (data), (count))
#else
#define GD_DUMP(layer, name, data, count) ((void)0)
#endif

int tiny_init(void)
{
#if defined(GD_DEBUG)
    {
    int8_t *const gd_arenas[1] = { GD_ARENA_BLOCK_NPURAM };
    int a, i;
    for (a = 0; a < 1; ++a) {
        for (i = 0; i < GD_GUARD_BYTES; ++i) {
            gd_arenas[a][i] = GD_GUARD_VALUE;
            gd_arenas[a][GD_GUARD_BYTES + gd_arena_bytes[a] + i] = GD_GUARD_VALUE;
        }
    }
    }
#endif
    return 0;
}

int8_t *tiny_input(int index)
{
    if (index == 0) {
        return T0;
    }
    return NULL;
}

const int8_t *tiny_output(int index)
{
    if (index == 0) {
        return T5;
    }
    if (index == 1) {
        return T9;
    }
    return NULL;
}

const char *tiny_input_name(int index)
{
    return (index >= 0 && index < TINY_NUM_INPUTS) ? gd_input_names[index] : NULL;
}

const char *tiny_output_name(int index)
{
    return (index >= 0 && index < TINY_NUM_OUTPUTS) ? gd_output_names[index] : NULL;
}

int tiny_run(void)
{
    GD_MARK(-1);
    /* op c1 (Conv): 55296 MACs */
    { gd_conv_s8(&tiny_op0_p, &(const gd_band_t){0, 16, 0}, T0, T1); }
    GD_DUMP(0, "r1", T1, 3072);
    GD_CHECK_GUARDS(0);
    GD_MARK(0);
    /* op pool1 (MaxPool): 3072 MACs */
    { gd_maxpool_s8(&tiny_op1_p, &(const gd_band_t){0, 8, 0}, T1, T2); }
    GD_DUMP(1, "p1", T2, 768);
    GD_CHECK_GUARDS(1);
    GD_MARK(1);
    /* op s1 (Conv): 3072 MACs */
    { gd_conv_s8(&tiny_op3_p, &(const gd_band_t){0, 16, 0}, T1, T4); }
    GD_DUMP(2, "s1o", T4, 384);
    GD_CHECK_GUARDS(2);
    GD_MARK(2);
    /* op c2 (Conv): 55296 MACs */
    { gd_conv_s8(&tiny_op2_p, &(const gd_band_t){0, 8, 0}, T2, T3); }
    GD_DUMP(3, "r2", T3, 768);
    GD_CHECK_GUARDS(3);
    GD_MARK(3);
    /* op sigmoid (Sigmoid): 384 MACs */
    { gd_lut_s8(&tiny_op4_p, T4, T5, 384); }
    GD_DUMP(4, "score", T5, 384);
    GD_CHECK_GUARDS(4);
    GD_MARK(4);
    /* op dw (Conv): 6912 MACs */
    { gd_conv_s8(&tiny_op5_p, &(const gd_band_t){0, 8, 0}, T3, T6); }
    GD_DUMP(5, "dwo", T6, 768);
    GD_CHECK_GUARDS(5);
    GD_MARK(5);
    /* op residual (Add): 768 MACs */
    { gd_add_s8(&tiny_op6_p, T6, T3, T7); }
    GD_DUMP(6, "res", T7, 768);
    GD_CHECK_GUARDS(6);
    GD_MARK(6);
    /* op d1 (Conv): 3072 MACs */
    { gd_conv_s8(&tiny_op7_p, &(const gd_band_t){0, 8, 0}, T7, T8); }
    GD_DUMP(7, "d1o", T8, 384);
    GD_CHECK_GUARDS(7);
    GD_MARK(7);
    /* op div (L2Norm): 1152 MACs */
    { gd_l2norm_s8(&tiny_op8_p, T8, T9); }
    GD_DUMP(8, "desc", T9, 384);
    GD_CHECK_GUARDS(8);
    GD_MARK(8);
    return 0;
}
