/* bench_main.c - counts the instructions of every step of gd_model_run on QEMU's mps3-an547.
 *
 * Run under `qemu-system-arm -icount shift=0`: virtual time then advances 1 ns per executed
 * instruction, and SysTick (processor clock, 32 MHz of virtual time) ticks every 31.25
 * instructions; the wrap of its 24-bit counter is counted in the SysTick exception, so a
 * reading is a 64-bit tick count. gd_profile_mark(k) (GD_PROFILE) stores a reading after step
 * k; a calibration loop of a known instruction count (2 per iteration) measures the
 * instructions per tick, and two back-to-back marks measure the cost of one mark, which the
 * script subtracts. Readings go to marks.bin through semihosting.
 * With the keypoint post-processing compiled in (GD_KP_ENABLED), it runs once on the outputs
 * after gd_model_run as the firmware would (threshold, NMS, top-K; then the descriptors), and
 * post.bin gets four words: readings before, between and after the two parts, and the number of
 * keypoints.
 */
#include <stdint.h>

#include "gd_model.h"
#include "semihost.h"
#if GD_KP_ENABLED
#include "gd_keypoints.h"
#endif

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define MAX_MARKS 4096
#define CALIBRATION_LOOPS 1000000u

static volatile uint32_t wraps;
static uint64_t marks[MAX_MARKS + 8];
static int32_t count;

void systick_handler(void)
{
    wraps++;
}

static uint64_t now(void)
{
    uint32_t w, v;
    do {
        w = wraps;
        v = SYST_CVR;
    } while (w != wraps);
    return ((uint64_t)w << 24) + (uint64_t)(0xFFFFFFu - v);
}

#if GD_KP_ENABLED
static gd_keypoint_t keypoints[GD_KP_TOP_K];
#if GD_KP_DESC_OUTPUT >= 0
static int16_t descriptors[GD_KP_TOP_K * GD_KP_DESC_D];
#endif

/* One frame of post-processing; post[0..3] as described above. */
static void post_process(uint64_t post[4])
{
    static const gd_kp_params_t kp = {GD_KP_HEIGHT, GD_KP_WIDTH, GD_KP_OFFSET, GD_KP_RADIUS, GD_KP_BORDER, GD_KP_TOP_K};
    const int8_t *heat = gd_model_output(GD_KP_HEAT_OUTPUT);
    int32_t level = GD_KP_THRESHOLD_LEVEL, n;
    post[0] = now();
    if (GD_KP_ADAPTIVE) {
        level = gd_kp_ema(0, gd_kp_top_pixel_mean(heat, GD_KP_HEIGHT * GD_KP_WIDTH, GD_KP_ADAPTIVE_K), 1);
    }
    n = gd_kp_detect(&kp, heat, level, keypoints);
    post[1] = now();
#if GD_KP_DESC_OUTPUT >= 0
    gd_kp_describe(gd_model_output(GD_KP_DESC_OUTPUT), GD_KP_DESC_D, GD_KP_DESC_HC, GD_KP_DESC_WC, GD_KP_DESC_CELL,
                   GD_KP_DESC_ZERO_POINT, keypoints, n, descriptors);
#endif
    post[2] = now();
    post[3] = (uint64_t)n;
}
#endif

void gd_profile_mark(int step)
{
    if (step + 1 < MAX_MARKS) {
        marks[step + 1] = now();
        count = step + 2;
    }
}

static void spin(uint32_t n)
{
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

int main(void)
{
    uint64_t head[4];
    uint32_t seed = 12345u;
    int i, h;
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* enable, exception on wrap, processor clock */
    for (i = 0; i < GD_NUM_INPUTS; ++i) {
        static const int32_t sizes[GD_NUM_INPUTS] = GD_INPUT_SIZES;
        int8_t *x = gd_model_input(i);
        int32_t k;
        for (k = 0; k < sizes[i]; ++k) {
            seed = seed * 1103515245u + 12345u;
            x[k] = (int8_t)(seed >> 24);
        }
    }
    if (gd_model_init() != 0) {
        return 3;
    }
    head[0] = now();
    spin(CALIBRATION_LOOPS);
    head[1] = now();
    gd_profile_mark(-1);
    gd_profile_mark(0);
    head[2] = marks[1] - marks[0]; /* an empty bracket: the cost of one mark */
    head[3] = (uint64_t)CALIBRATION_LOOPS;
    if (gd_model_run() != 0) {
        return 4;
    }
#if GD_KP_ENABLED
    {
        uint64_t post[4];
        post_process(post);
        h = sh_open("post.bin", 1);
        if (h < 0 || sh_write(h, post, sizeof(post)) != 0) {
            return 2;
        }
        sh_close(h);
    }
#endif
    h = sh_open("marks.bin", 1);
    if (h < 0 || sh_write(h, head, sizeof(head)) != 0 || sh_write(h, marks, (size_t)count * sizeof(uint64_t)) != 0) {
        return 2;
    }
    sh_close(h);
    return 0;
}
