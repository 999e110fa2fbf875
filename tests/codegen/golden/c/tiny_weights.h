/* tiny_weights.h - constant arrays of "tiny": weights, biases, per-channel
 * multipliers and shifts, tables. Generated file. */
#ifndef TINY_WEIGHTS_H
#define TINY_WEIGHTS_H

#include "gd_kernels.h"

extern const int32_t tiny_op0_output_multiplier[8];
extern const int32_t tiny_op0_output_shift[8];
extern const int8_t tiny_op0_weights[144];
extern const int32_t tiny_op0_bias[8];
extern const int32_t tiny_op3_output_multiplier[1];
extern const int32_t tiny_op3_output_shift[1];
extern const int8_t tiny_op3_weights[8];
extern const int32_t tiny_op3_bias[1];
extern const int32_t tiny_op2_output_multiplier[8];
extern const int32_t tiny_op2_output_shift[8];
extern const int8_t tiny_op2_weights[576];
extern const int32_t tiny_op2_bias[8];
extern const int8_t tiny_op4_table[256];
extern const int32_t tiny_op5_output_multiplier[8];
extern const int32_t tiny_op5_output_shift[8];
extern const int8_t tiny_op5_weights[72];
extern const int32_t tiny_op5_bias[8];
extern const int32_t tiny_op7_output_multiplier[4];
extern const int32_t tiny_op7_output_shift[4];
extern const int8_t tiny_op7_weights[32];
extern const int32_t tiny_op7_bias[4];

#endif /* TINY_WEIGHTS_H */
