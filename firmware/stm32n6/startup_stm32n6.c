/* startup_stm32n6.c - reset handler and vector table for the STM32N657 (Cortex-M55), no HAL.
 *
 * Development-mode image: the debugger (or ST's FSBL) loads every section to its RAM
 * address, so .data needs no copy; .bss is zeroed here. The NPU RAMs (AXISRAM3..6) are
 * powered down at reset and must be enabled before the arenas placed there are touched:
 * gd_board_enable_npu_ram() does it (board.c), before main().
 * HAL plug-in point: replace the weak gd_board_init() with HAL_Init() + SystemClock_Config()
 * (CPU 800 MHz / NPU 1 GHz as in ST's getting-started projects).
 */
#include <stdint.h>

extern uint32_t __bss_start__, __bss_end__, __stack_top__;
extern int main(void);
void gd_board_enable_npu_ram(void);

void reset_handler(void);
void default_handler(void);

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

void reset_handler(void)
{
    uint32_t *p;
    SCB_CPACR |= (0xFu << 20); /* CP10/CP11: the FPU (hard-float ABI) */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    gd_board_enable_npu_ram();
    for (p = &__bss_start__; p < &__bss_end__; p++) {
        *p = 0u;
    }
    (void)main();
    for (;;) {
    }
}

void default_handler(void)
{
    for (;;) {
    }
}

typedef void (*vector_t)(void);

/* The 16 Cortex-M system vectors; device interrupts are not used by the model. */
__attribute__((section(".vectors"), used)) static const vector_t vectors[16] = {
    (vector_t)(uintptr_t)&__stack_top__, reset_handler, default_handler, default_handler,
    default_handler, default_handler, default_handler, 0, 0, 0, 0, default_handler, default_handler, 0,
    default_handler, default_handler,
};
