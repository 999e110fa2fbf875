/* main.c - the STM32N6570-DK run loop: fill the input, run the generated model on the
 * Cortex-M55, print the latency (DWT cycles) and the first keypoints through gd_app_print.
 * The model code is plain C (gd_model.c + kernels); the NPU path is ST's (see README). */
#include <stdint.h>

#include "gd_keypoints.h"
#include "gd_model.h"

#ifndef GD_CPU_MHZ
#define GD_CPU_MHZ 800u /* STM32N6 overdrive CPU clock (ST getting-started projects) */
#endif
#ifndef GD_PRINT_KEYPOINTS
#define GD_PRINT_KEYPOINTS 5
#endif

void gd_board_init(void);
void gd_app_print(const char *text);
int gd_app_get_input(int index, int8_t *data, int32_t count);
void gd_cycles_start(void);
uint32_t gd_cycles_now(void);

static void print_uint(const char *label, uint32_t value, const char *unit)
{
    char buf[12];
    int i = (int)sizeof(buf) - 1;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(value % 10u));
        value /= 10u;
    } while (value != 0u && i > 0);
    gd_app_print(label);
    gd_app_print(&buf[i]);
    gd_app_print(unit);
}

#if GD_KP_ENABLED
static gd_keypoint_t keypoints[GD_KP_TOP_K];
#endif

int main(void)
{
    static const int32_t input_sizes[GD_NUM_INPUTS] = GD_INPUT_SIZES;
    int i;
    uint32_t frame = 0;
    gd_board_init();
    gd_cycles_start();
    if (gd_model_init() != 0) {
        gd_app_print("gd_model_init failed\r\n");
        return 1;
    }
    for (;;) {
        uint32_t t0, cycles;
        for (i = 0; i < GD_NUM_INPUTS; ++i) {
            (void)gd_app_get_input(i, gd_model_input(i), input_sizes[i]);
        }
        t0 = gd_cycles_now();
        if (gd_model_run() != 0) {
            gd_app_print("gd_model_run: arena guard fault\r\n");
            return 2;
        }
        cycles = gd_cycles_now() - t0;
        print_uint("frame ", frame++, "");
        print_uint(": ", cycles, " cycles");
        print_uint(" = ", cycles / GD_CPU_MHZ, " us\r\n");
#if GD_KP_ENABLED
        {
            static const gd_kp_params_t kp = {GD_KP_HEIGHT, GD_KP_WIDTH, GD_KP_OFFSET, GD_KP_RADIUS,
                                              GD_KP_BORDER, GD_KP_TOP_K};
            static int32_t ema = 0;
            const int8_t *heat = gd_model_output(GD_KP_HEAT_OUTPUT);
            int32_t level = GD_KP_THRESHOLD_LEVEL, n, k;
            if (GD_KP_ADAPTIVE) { /* the paper's EMA of the top-pixel mean, frame by frame */
                ema = gd_kp_ema(ema, gd_kp_top_pixel_mean(heat, GD_KP_HEIGHT * GD_KP_WIDTH, GD_KP_ADAPTIVE_K), frame == 1u);
                level = ema;
            }
            n = gd_kp_detect(&kp, heat, level, keypoints);
            print_uint("  keypoints: ", (uint32_t)n, "\r\n");
            for (k = 0; k < n && k < GD_PRINT_KEYPOINTS; ++k) {
                print_uint("  x ", (uint32_t)keypoints[k].x, "");
                print_uint(" y ", (uint32_t)keypoints[k].y, "");
                print_uint(" level ", (uint32_t)keypoints[k].level, "\r\n");
            }
        }
#endif
    }
}
